"""Butterfly valve law, eq. (19), regularised with twin_numerics.regroot.reg_root.

Paper (19): m_n = K_qm * u_val * sqrt(max(p_u, p_d) - min(p_u, p_d)) * sgn(p_u - p_d).
Here ``u`` is the opening fraction 0..1 and ``k_qm`` the full-open gain Cd * A_v * sqrt(2 rho)
[kg/(s Pa^0.5)] (docs/model-notes.md (Aeromovel), "Valve law"). sqrt(|dp|) sgn(dp) is replaced by
reg_root(dp, delta): exact for |dp| >= delta, a C2 odd quintic below, finite slope at dp = 0.
"""
from twin_numerics.jit import jitable
from twin_numerics.regroot import reg_root

__all__ = ["valve_flow", "shared_valve_flow", "reg_root"]


def valve_flow(k_qm, u, p_u, p_d, delta):
    """Eq. (19): mass flow from the p_u side to the p_d side [kg/s] (negative = reverse).

    k_qm [kg/(s Pa^0.5)], u opening [0..1], p_u, p_d [Pa], delta regularisation band [Pa].
    """
    if u <= 0.0:
        return 0.0
    return k_qm * u * reg_root(p_u - p_d, delta)


valve_flow = jitable(valve_flow)


def shared_valve_flow(k_qm, u, share, p_u, p_d, delta):
    """Eq. (19) for the part ``share`` [0..1] of a valve's opening that feeds one side of a junction
    (Vp1 while the pistons cross the PPU junction, docs/model-notes.md Aeromovel §6) [kg/s]."""
    if u <= 0.0 or share <= 0.0:
        return 0.0
    return k_qm * u * share * reg_root(p_u - p_d, delta)


shared_valve_flow = jitable(shared_valve_flow)
