"""Anti-stall valve and compressor map: rod position y -> valve opening -> bleed mass flow ->
shift of the compressor operating point and its stall margin.

The paper gives only "the valve evacuates no more than 3 % of the compressor mass flow M_a" (sec. 2);
the rest is an ASSUMPTION of this twin (docs/model-notes.md (anti-stall), "Valve and compressor map"):

* opening    h = clip((y - y_crack) / (y_full - y_crack), 0, 1)                           [-]
* bleed      m_b = h * b_max * M_a,  b_max = 0.03                                          [kg/s]
* core flow  the turbine nozzle is choked, so the flow the engine core swallows is
             M_core = K_t p2*,  K_t = M_design / p2_design                                 [kg/s]
  and the compressor delivers M_a = M_core + m_b = K_t p2* / (1 - h b_max)
* pressure ratio  pi = p2* / p1*, inlet total pressure p1* = p_H (static engine, no ram)
* stall (surge) line  pi_s(M) = 1 + (pi_s,design - 1) (M / M_design)^n_s,
  pi_s,design = pi_design (1 + SM_design)
* stall margin  SM = pi_s(M_a) / pi - 1     (> 0: stable side of the stall line)
Opening the valve moves the operating point to a larger M_a at the same pi, away from the stall
line: dSM > 0.
"""
from dataclasses import dataclass

from twin_spec import require_order

from .params import GroupedParams, _f

__all__ = ["ValveParams", "valve_state"]


@dataclass(frozen=True)
class ValveParams(GroupedParams):
    """Valve and compressor-map parameters (SI). b_max <= 0.03 (paper: at most 3 % of M_a).

    Each field is a ``twin_spec`` param that names its YAML group (``valve.y_crack``), as
    AntistallParams does: the node's descriptors carry the range and the unit.
    """
    y_crack: float = _f(1.0e-3, "valve", lo=0.0, lo_open=False, unit="m",
                        description="rod travel where the valve starts to open")
    y_full: float = _f(9.0e-3, "valve", lo=0.0, unit="m",
                       description="rod travel where it is fully open")
    b_max: float = _f(0.03, "valve", lo=0.0, hi=0.03, unit="-",
                      description="bleed fraction of M_a fully open (paper sec. 2: at most 3 %)")
    M_design: float = _f(20.0, "compressor", lo=0.0, unit="kg/s",
                         description="compressor mass flow at the design point")
    p2_design: float = _f(6.0e5, "compressor", lo=0.0, unit="Pa",
                          description="compressor delivery pressure at the design point, absolute")
    SM_design: float = _f(0.15, "compressor", lo=0.0, unit="-",
                          description="stall margin at the design point without bleed")
    n_s: float = _f(1.4, "compressor", lo=0.0, unit="-",
                    description="exponent of the stall line pi_s(M)")

    def _check(self):
        require_order("valve.y_full", self.y_full, ">", "valve.y_crack", self.y_crack, "m")


def valve_state(y, p2, pH, vp):
    """Valve and compressor quantities for rod position y [m], p2* and p_H [Pa abs].

    Returns a dict: opening [-], bleed_mass_flow [kg/s], mass_flow (M_a) [kg/s],
    mass_flow_no_bleed [kg/s], pressure_ratio [-], stall_pressure_ratio [-], stall_margin [-],
    stall_margin_no_bleed [-], stall_margin_gain [-].
    """
    h = (y - vp.y_crack) / (vp.y_full - vp.y_crack)
    h = min(max(h, 0.0), 1.0)
    K_t = vp.M_design / vp.p2_design
    M0 = K_t * max(p2, 0.0)
    Ma = M0 / (1.0 - h * vp.b_max)
    mb = h * vp.b_max * Ma
    pi = max(p2, 1.0) / max(pH, 1.0)
    pi_d = vp.p2_design / 101325.0
    pis_d = pi_d * (1.0 + vp.SM_design)

    def pi_s(M):
        return 1.0 + (pis_d - 1.0) * (M / vp.M_design) ** vp.n_s

    sm = pi_s(Ma) / pi - 1.0
    sm0 = pi_s(M0) / pi - 1.0
    return {"opening": h, "bleed_mass_flow": mb, "mass_flow": Ma, "mass_flow_no_bleed": M0,
            "pressure_ratio": pi, "stall_pressure_ratio": pi_s(Ma), "stall_margin": sm,
            "stall_margin_no_bleed": sm0, "stall_margin_gain": sm - sm0}
