"""IEEE type AC1 alternator-rectifier exciter EXAC1 (PSS/E Model Library "EXAC1"; IEEE Committee
Report, "Excitation system models for power system stability studies", IEEE Trans. PAS-100(2), 1981,
type AC1; the later AC1A is IEEE Std 421.5-2005 sec. 6.1).

The equations, saturation and rectifier are the AC family's (:mod:`modelgen.devices.ac_exciter`):
the regulator :math:`K_A/(1+sT_A)` with **non-windup** limits [V_Rmin, V_Rmax] drives the
alternator field directly (:math:`V_R = V_A`), no limit on :math:`V_E` (as the 1981 model), rate
feedback from :math:`V_{FE}`.  Not modelled: load compensation, the UEL/OEL inputs.
"""
from __future__ import annotations

from modelgen.devices.ac_exciter import ACExciter, columns
from modelgen.registry import register

__all__ = ["EXAC1"]


@register
class EXAC1(ACExciter):
    name = "exac1"
    data = columns("TR TB TC KA TA VRMAX VRMIN TE KF TF KC KD KE E1 SE1 E2 SE2")
    lead_lags = (("TC", "TB"),)
    ordered = (("VRMAX", "VRMIN"),)
    regulator_limits = ("VRMIN", "VRMAX")
