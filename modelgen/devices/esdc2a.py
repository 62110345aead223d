"""IEEE type DC2A exciter ESDC2A (PSS/E Model Library "ESDC2A"; IEEE Std 421.5-2005 sec. 5.2, DC2A,
kept in IEEE Std 421.5-2016 Annex H: the regulator is supplied from the generator terminals, so
its limits scale with :math:`V_t`).

The equations, saturation and the K_E = 0 rule are the DC family's
(:mod:`modelgen.devices.dc_exciter`): lead-lag :math:`(1+sT_C)/(1+sT_B)`, regulator limits
:math:`[V_t V_{Rmin}, V_t V_{Rmax}]` applied as a clamp of the regulator output (windup: the
standard draws them non-windup, but limits that move with :math:`V_t` are not in the device
contract), the rate feedback :math:`sK_F/(1+sT_{F1})` of :math:`E_{fd}`.
Not modelled: SWITCH (0 only), load compensation, the UEL/OEL inputs (see the family module).
"""
from __future__ import annotations

from modelgen.devices.dc_exciter import DCExciter, dc_data
from modelgen.registry import register

__all__ = ["ESDC2A"]


@register
class ESDC2A(DCExciter):
    name = "esdc2a"
    data = dc_data(lead_lag=True, tf="TF1")
    lead_lags = (("TC", "TB"),)
    terminal_limits = True
    limited_states = ()
