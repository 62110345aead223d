"""IEEE type 1 (1979) / type DC1 (1981) exciter IEEEX1 (PSS/E Model Library "IEEEX1"; IEEE Committee
Report, "Excitation system models for power system stability studies", IEEE Trans. PAS-100(2), 1981,
type DC1; IEEE Std 421.5-2016 keeps it as DC1A in Annex H).

The equations, limits, saturation and the K_E = 0 rule are the DC family's
(:mod:`modelgen.devices.dc_exciter`): lead-lag :math:`(1+sT_C)/(1+sT_B)`, **non-windup** regulator
limits [V_Rmin, V_Rmax], the rate feedback :math:`sK_F/(1+sT_{F1})` of :math:`E_{fd}`.
Not modelled: SWITCH (0 only), load compensation, the UEL/OEL inputs (see the family module).
"""
from __future__ import annotations

from modelgen.devices.dc_exciter import DCExciter, dc_data
from modelgen.registry import register

__all__ = ["IEEEX1"]


@register
class IEEEX1(DCExciter):
    name = "ieeex1"
    data = dc_data(lead_lag=True, tf="TF1")
    lead_lags = (("TC", "TB"),)
