"""IEEE type 1 exciter IEEET1 (PSS/E Model Library "IEEET1"; IEEE Committee Report, "Computer
representation of excitation systems", IEEE Trans. PAS-87(6), 1968, type 1 — the DC-commutator
exciter with a continuously acting regulator).

The equations, limits, saturation and the K_E = 0 rule are the DC family's
(:mod:`modelgen.devices.dc_exciter`): no lead-lag, **non-windup** regulator limits
[V_Rmin, V_Rmax], the rate feedback :math:`sK_F/(1+sT_F)` of :math:`E_{fd}` (column TF).
Not modelled: SWITCH (0 only), load compensation, the UEL/OEL inputs (see the family module).
"""
from __future__ import annotations

from modelgen.devices.dc_exciter import DCExciter, dc_data
from modelgen.registry import register

__all__ = ["IEEET1"]


@register
class IEEET1(DCExciter):
    name = "ieeet1"
    data = dc_data(lead_lag=False, tf="TF")
    tf_column = "TF"
