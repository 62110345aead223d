"""IEEE type DC1A exciter ESDC1A (PSS/E Model Library "ESDC1A"; IEEE Std 421.5-2005 sec. 5.1, DC1A,
kept in IEEE Std 421.5-2016 Annex H).

The equations, limits, saturation and the K_E = 0 rule are the DC family's
(:mod:`modelgen.devices.dc_exciter`): lead-lag :math:`(1+sT_C)/(1+sT_B)`, **non-windup** regulator
limits [V_Rmin, V_Rmax], the rate feedback :math:`sK_F/(1+sT_{F1})` of :math:`E_{fd}`.
Not modelled: SWITCH (0 only), load compensation, the UEL/OEL inputs (see the family module).
"""
from __future__ import annotations

from modelgen.devices.dc_exciter import DCExciter, dc_data
from modelgen.registry import register

__all__ = ["ESDC1A"]


@register
class ESDC1A(DCExciter):
    name = "esdc1a"
    data = dc_data(lead_lag=True, tf="TF1")
    lead_lags = (("TC", "TB"),)
