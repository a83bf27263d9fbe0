"""The trajectory controller's tick compiled with numba: ``TrajectoryController.update`` (profile
sampling, reference governor, ``CascadeController.step`` / ``desired_force`` / ``_blower_speed``)
as one compiled call, ``step`` (the re-planning decision, then ``tick``), over explicit float64
arrays; ``CompiledTrajectoryController`` is the Python side with ``TrajectoryController``'s
interface (``update``, ``set_mass``, ``limits``, ``cascade.p``) and the node's ``tick_list`` on the
input vector its callbacks fill.

The Python classes (``control.trajectory``, ``control.propulsion``, ``control.profile``) stay the
reference (and the implementation without numba, in the analysis code and with the air-brake
stand-in): ``tick`` makes the same floating-point operations in the same order, so that the
references and the commands are the same bits
(``test_compiled_trajectory_tick_matches_the_python_controller_tick_for_tick``). Python's ``min`` /
``max`` are ``_min`` / ``_max`` (the same choice on ties and NaN). Python's ``y ** 2`` and
``d ** 3`` are libm's ``pow``, which is not always ``y * y`` (1 ulp apart for ~0.1 % of the values);
LLVM folds a constant ``** 2.0`` into ``y * y``, so the exponents come from the parameter vector
(``P_TWO``, ``P_THREE``: run-time values, a call of the same ``pow``).

The entry point is ``step``: it decides, with the conditions of ``TrajectoryController.update``,
whether the leg must be planned first, and returns PLAN_REST / PLAN_STOP without touching the
state if so. The planning itself stays in Python (``CompiledTrajectoryController.tick_list``), once
per leg: ``plan_rest_to_rest`` at the entry of a propelling phase, ``plan_stop`` when ``stop_now``
rises; the planned ``Profile``'s pieces are written into the state and ``step`` is called again.
The inputs (set-point, measurements) are the vector ``I`` (``I_*``), which the node fills as the
messages arrive. The phase string becomes a code (``phase_code``, ``PHASE_CODES``; any other
string is ``PH_OTHER``, or ``PH_OTHER_FG`` when it starts with "fg", which is all the Python tells
apart), the commands come back as numbers (``ppu_mode``: 0 pull, 1 push); ``update`` builds the
Python controller's dict from them.

State ``S`` (float64, ``N_S``; NaN stands for the Python's None):

* the trajectory controller: ``S_TAU`` profile time tau [s] (advanced by the reference governor),
  ``S_T_PREV`` time of the previous tick [s] (NaN: none), ``S_DIR`` direction of the leg (+1 / -1),
  ``S_XR`` the reference position of the previous tick [m], ``S_LAST_PPU`` the PPU mode at the end
  of the propulsion (0 pull, 1 push);
* the profile (``control.profile.Profile``, constant-jerk pieces, module docstring there):
  ``S_HAVE_PROFILE`` (0: None), ``S_PROF_T0`` [s], ``S_PROF_TARGET`` [m], ``S_PROF_DURATION`` [s],
  ``S_PROF_END`` end position [m], ``S_PROF_N`` number of pieces (<= ``MAX_PIECES`` = 7); piece k at
  ``S_PIECES + k * PIECE_SIZE``: ``PC_T`` start time [s], ``PC_X`` [m], ``PC_V`` [m/s], ``PC_A``
  [m/s^2] the state at its start, ``PC_D`` duration [s], ``PC_J`` jerk [m/s^3], ``PC_SEG`` segment;
* the cascade (``CascadeController``): ``S_A_CMD`` commanded acceleration of the previous tick
  [m/s^2] (NaN: None), ``S_INT`` integral of the speed error [m], ``S_T_CASC`` time of the previous
  outer-loop step [s] (NaN: None), ``S_DPP_T`` / ``S_DPP_A`` time [s] and a_ref [m/s^2] of the
  previous inner-loop step (``_dp_des_prev``; NaN time: None), ``S_VENTED`` (0 / 1), ``S_PHASE`` its
  phase code (-1: None), ``S_MASS`` mass used [kg], ``S_M_EST`` last mass estimate [kg],
  ``S_EST_OK`` (0 / 1: the estimate may be used), ``S_HAVE_LAST`` (0: ``last`` is empty) and the last
  commands at ``S_LAST + C_*``.

Commands (``C_*``, offsets in ``S_LAST`` and ``O_CMD``): ``C_VP1``, ``C_VA1``, ``C_VA2`` openings
[-], ``C_PPU`` (0 pull, 1 push), ``C_BLOWER`` blower speed [rad/s], ``C_BRAKE`` brake pressure [Pa].

Output ``O`` (float64, ``N_O``): ``O_X_REF`` [m], ``O_V_REF`` [m/s], ``O_A_REF`` [m/s^2],
``O_TARGET`` [m], ``O_SEGMENT`` (the reference), the commands at ``O_CMD + C_*``, ``O_OWNED`` which
keys the controller owns in the phase (``OWN_NONE`` safe_stop, ``OWN_ALWAYS`` ppu_mode and blower
speed, ``OWN_PROPELLING`` all six).

Parameters ``P`` (float64, ``N_P``, ``pack_params``): the ``CascadeParams`` (``P_MODE`` ...
``P_VALVE_STEP``, their names and units there), the governor (``P_GOV_LAG_M`` lag [m] above which
tau slows, ``P_GOV_SPAN_M`` over which it stops [m]) and the controller's model of the plant:

* eq. (1) and (5): ``P_M_WHEELS`` n J / r^2 [kg], ``P_SEAL_COULOMB_N`` [N], ``P_SEAL_VISCOUS_NSPM``
  [N s/m], ``P_K_DRAG`` 1/2 c_D A rho [kg/m], ``P_GRAVITY_MPS2``, ``P_MU`` adhesion friction
  coefficient [-], the line (``control.line_model``): ``P_SIN_MAX`` [-], ``P_RAMP_START_M``,
  ``P_RAMP_END_M``, ``P_KAPPA_MAX`` [1/m], ``P_CURVE_START_M``, ``P_CURVE_END_M``,
  ``P_TRANSITION_M`` [m]; ``P_PISTON_AREA_M2`` A_al;
* eq. (12)/(14): ``P_PATM_PA``, ``P_RT`` R T [J/kg], ``P_RKT`` R k T [J/kg], ``P_GAMMA`` k [-],
  ``P_PIPE_AREA_M2`` A, ``P_MIN_LENGTH_M``, ``P_PIPE_END_G_M``, ``P_PIPE_END_F_M`` [m];
* eq. (19): ``P_VP_K``, ``P_VA_K``, ``P_PPU_K`` K_qm [kg/(s Pa^0.5)];
* eq. (18): ``P_OMEGA_MAX_RADPS``, ``P_M_MAX_KGPS``, ``P_P_MAX_PA``, ``P_RHO_BLOW_KGPM3``;
* ``P_TWO`` = 2.0, ``P_THREE`` = 3.0 (the exponents, above).
"""
from __future__ import annotations

import math

import numpy as np

from twin_numerics import jit as _jit
from twin_numerics.jit import jit, jitable

from aeromovel_twin.control.line_model import LineShape
from aeromovel_twin.control.profile import ProfileLimits, plan_rest_to_rest, plan_stop
from aeromovel_twin.control.propulsion import CascadeParams
from aeromovel_twin.control.trajectory import OWNED_ALWAYS, OWNED_PROPELLING
from aeromovel_twin.control.trip_sequencer import PROPEL_PHASES
from aeromovel_twin.model.blower import blower_flow
from aeromovel_twin.model.line import smooth_box
from aeromovel_twin.model.params import AeromovelParams
from twin_spec import ParameterError

__all__ = ["CompiledTrajectoryController", "step", "tick", "pack_params", "phase_code", "PHASE_CODES", "N_S", "N_P",
           "N_O", "outputs_list", "COMMAND_KEYS", "COMMAND_SLOTS", "OWNED_KEYS", "PPU_MODES"]

# -- phase codes ------------------------------------------------------------------------------
(PH_WAITING, PH_GF_PULL, PH_GF_PUSH, PH_FG_PULL, PH_FG_PUSH, PH_GF_BRAKING, PH_FG_BRAKING,
 PH_SAFE_STOP, PH_STOPPED_FAZENDA, PH_STOPPED_GASOMETRO, PH_STOPPED_LINE, PH_DONE, PH_OTHER,
 PH_OTHER_FG) = range(14)
PH_NONE = -1
PHASE_CODES = {"waiting": PH_WAITING, "gf_pull": PH_GF_PULL, "gf_push": PH_GF_PUSH,
               "fg_pull": PH_FG_PULL, "fg_push": PH_FG_PUSH, "gf_braking": PH_GF_BRAKING,
               "fg_braking": PH_FG_BRAKING, "safe_stop": PH_SAFE_STOP,
               "stopped_fazenda": PH_STOPPED_FAZENDA, "stopped_gasometro": PH_STOPPED_GASOMETRO,
               "stopped_line": PH_STOPPED_LINE, "done": PH_DONE}
assert all(PHASE_CODES[p] in (PH_GF_PULL, PH_GF_PUSH, PH_FG_PULL, PH_FG_PUSH)
           for p in PROPEL_PHASES) and len(PROPEL_PHASES) == 4

# -- state ------------------------------------------------------------------------------------
(S_TAU, S_T_PREV, S_DIR, S_XR, S_LAST_PPU, S_TRAJ_PHASE, S_STOP_NOW,
 S_HAVE_PROFILE, S_PROF_T0, S_PROF_TARGET, S_PROF_DURATION, S_PROF_END, S_PROF_N,
 S_A_CMD, S_INT, S_T_CASC, S_DPP_T, S_DPP_A, S_VENTED, S_PHASE, S_MASS, S_M_EST, S_EST_OK,
 S_HAVE_LAST, S_LAST) = range(25)
C_VP1, C_VA1, C_VA2, C_PPU, C_BLOWER, C_BRAKE = range(6)
N_CMD = 6
PC_T, PC_X, PC_V, PC_A, PC_D, PC_J, PC_SEG = range(7)
PIECE_SIZE = 7
MAX_PIECES = 7
S_PIECES = S_LAST + N_CMD
N_S = S_PIECES + MAX_PIECES * PIECE_SIZE

# -- inputs (``CompiledTrajectoryController.inputs``: the set-point and the measurements) ---------
I_TARGET, I_STOP_NOW, I_X, I_V, I_P1, I_P2, I_PD, I_HAVE_PD, I_MASS, I_MASS_NEW, N_I = range(11)
# (I_MASS: the last mass estimate [kg] received, I_MASS_NEW = 1: not yet handed to set_mass;
# ``step`` does that before anything else, as a set_mass call between two ticks would)
#: what ``step`` asks of the Python side before it can tick: nothing, a rest-to-rest leg from the
#: measured position to the target, a stop from the current reference
PLAN_NONE, PLAN_REST, PLAN_STOP = 0, 1, 2

# -- output -----------------------------------------------------------------------------------
O_X_REF, O_V_REF, O_A_REF, O_TARGET, O_SEGMENT, O_CMD = range(6)
O_OWNED = O_CMD + N_CMD
N_O = O_OWNED + 1
OWN_NONE, OWN_ALWAYS, OWN_PROPELLING = 0, 1, 2
# (the wrapper reads the commands at these positions of O.tolist())
assert (O_CMD + C_VP1, O_CMD + C_VA1, O_CMD + C_VA2, O_CMD + C_PPU, O_CMD + C_BLOWER,
        O_CMD + C_BRAKE) == (5, 6, 7, 8, 9, 10)

# -- parameters -------------------------------------------------------------------------------
(P_MODE, P_K_X, P_K_V, P_K_I, P_A_CMD_MAX, P_J_CMD_MAX, P_GRADE_PREVIEW, P_K_P, P_NOMINAL_MASS,
 P_MASS_AFTER, P_BLOWER_SPEED, P_VENT_MARGIN, P_HOLD_PRESSURE, P_BLOWER_MARGIN, P_VENT_DEADBAND,
 P_VALVE_STEP,
 P_GOV_LAG_M, P_GOV_SPAN_M,
 P_M_WHEELS, P_SEAL_COULOMB_N, P_SEAL_VISCOUS_NSPM, P_K_DRAG, P_GRAVITY_MPS2, P_MU, P_SIN_MAX,
 P_RAMP_START_M, P_RAMP_END_M, P_KAPPA_MAX, P_CURVE_START_M, P_CURVE_END_M, P_TRANSITION_M,
 P_PISTON_AREA_M2,
 P_PATM_PA, P_RT, P_RKT, P_GAMMA, P_PIPE_AREA_M2, P_MIN_LENGTH_M, P_PIPE_END_G_M, P_PIPE_END_F_M,
 P_VP_K, P_VA_K, P_PPU_K,
 P_OMEGA_MAX_RADPS, P_M_MAX_KGPS, P_P_MAX_PA, P_RHO_BLOW_KGPM3,
 P_TWO, P_THREE) = range(49)
N_P = 49

#: CascadeParams field -> slot
_CASCADE_SLOTS = (("mode", P_MODE), ("k_x_1ps2", P_K_X), ("k_v_1ps", P_K_V), ("k_i_1ps2", P_K_I),
                  ("a_cmd_max_mps2", P_A_CMD_MAX), ("j_cmd_max_mps3", P_J_CMD_MAX),
                  ("grade_preview_s", P_GRADE_PREVIEW), ("k_p_1ps", P_K_P),
                  ("nominal_mass_kg", P_NOMINAL_MASS), ("mass_estimate_after_mps", P_MASS_AFTER),
                  ("blower_speed_radps", P_BLOWER_SPEED), ("vent_margin_pa", P_VENT_MARGIN),
                  ("hold_pressure_pa", P_HOLD_PRESSURE), ("blower_margin_pa", P_BLOWER_MARGIN),
                  ("vent_deadband_kgps", P_VENT_DEADBAND), ("valve_step", P_VALVE_STEP))


def pack_params(cascade: CascadeParams, plant: AeromovelParams, governor_m) -> np.ndarray:
    """The parameter vector ``P`` (module docstring): every constant evaluated as
    ``CascadeController.__init__`` / ``LineShape`` evaluate it."""
    P = np.zeros(N_P)
    for name, k in _CASCADE_SLOTS:
        P[k] = float(getattr(cascade, name))
    P[P_GOV_LAG_M], P[P_GOV_SPAN_M] = float(governor_m[0]), float(governor_m[1])
    vh, gs, ln = plant.vehicle, plant.gas, plant.line
    shape = LineShape(ln)
    P[P_M_WHEELS] = vh.n_wheels * vh.wheel_inertia_kgm2 / vh.wheel_radius_m ** 2
    P[P_SEAL_COULOMB_N] = vh.seal_coulomb_gf_n
    P[P_SEAL_VISCOUS_NSPM] = vh.seal_viscous_nspm
    P[P_K_DRAG] = 0.5 * vh.drag_coefficient * vh.frontal_area_m2 * gs.air_density_kgpm3
    P[P_GRAVITY_MPS2] = gs.gravity_mps2
    P[P_MU] = plant.adhesion.friction_coefficient
    P[P_SIN_MAX] = shape.sin_max
    P[P_RAMP_START_M], P[P_RAMP_END_M], tr_ramp = shape._ramp
    P[P_KAPPA_MAX] = shape.kappa_max
    P[P_CURVE_START_M], P[P_CURVE_END_M], tr_curve = shape._curve
    if tr_ramp != tr_curve:     # (one LineParams.transition_m for both)
        raise ValueError("pack_params: the ramp and the curve have different transitions")
    P[P_TRANSITION_M] = tr_ramp
    P[P_PISTON_AREA_M2] = vh.piston_area_m2
    P[P_PATM_PA] = gs.atmospheric_pressure_pa
    RT = gs.gas_constant_jpkgk * gs.temperature_k
    P[P_RT] = RT
    P[P_RKT] = RT * gs.heat_capacity_ratio
    P[P_GAMMA] = gs.heat_capacity_ratio
    P[P_PIPE_AREA_M2] = plant.chambers.pipe_area_m2
    P[P_MIN_LENGTH_M] = plant.chambers.min_length_m
    P[P_PIPE_END_G_M] = ln.pipe_end_gasometro_m
    P[P_PIPE_END_F_M] = ln.pipe_end_fazenda_m
    P[P_VP_K] = plant.valves.vp_k_qm
    P[P_VA_K] = plant.valves.va_k_qm
    P[P_PPU_K] = plant.valves.ppu_k_qm
    bl = plant.blower
    P[P_OMEGA_MAX_RADPS] = bl.omega_max_radps
    P[P_M_MAX_KGPS] = bl.mass_flow_max_kgps
    P[P_P_MAX_PA] = bl.pressure_max_pa
    P[P_RHO_BLOW_KGPM3] = bl.reference_density_kgpm3
    P[P_TWO] = 2.0
    P[P_THREE] = 3.0
    return P


def initial_state(nominal_mass_kg) -> np.ndarray:
    """``S`` of a new controller (TrajectoryController.__init__ / CascadeController.reset)."""
    S = np.zeros(N_S)
    S[S_T_PREV] = math.nan
    S[S_DIR] = 1.0
    S[S_A_CMD] = math.nan
    S[S_T_CASC] = math.nan
    S[S_DPP_T] = math.nan
    S[S_PHASE] = PH_NONE
    S[S_TRAJ_PHASE] = PH_NONE
    S[S_MASS] = float(nominal_mass_kg)
    S[S_M_EST] = math.nan
    return S


# -- compiled helpers ---------------------------------------------------------------------------
def _min(a, b):
    """Python's min(a, b) (a on a tie, a when either is NaN unless b < a)."""
    return b if b < a else a


_min = jitable(_min)


def _max(a, b):
    """Python's max(a, b)."""
    return b if b > a else a


_max = jitable(_max)


def _is_propel(ph):
    return ph == PH_GF_PULL or ph == PH_GF_PUSH or ph == PH_FG_PULL or ph == PH_FG_PUSH


_is_propel = jitable(_is_propel)


def _is_fg(ph):
    """The phase string starts with "fg"."""
    return ph == PH_FG_PULL or ph == PH_FG_PUSH or ph == PH_FG_BRAKING or ph == PH_OTHER_FG


_is_fg = jitable(_is_fg)


def _dp_floor(dp):
    return dp if dp > 200.0 else 200.0


_dp_floor = jitable(_dp_floor)


def set_mass(S, P, m):
    """CascadeController.set_mass (m a float [kg])."""
    S[S_M_EST] = m
    nom = P[P_NOMINAL_MASS]
    if S[S_EST_OK] != 0.0 and math.isfinite(m) and 0.3 * nom <= m <= 3.0 * nom:
        S[S_MASS] = m


set_mass = jitable(set_mass)


def _sample(S, P, t_s):
    """Profile.sample: (x_ref [m], v_ref [m/s], a_ref [m/s^2], segment) at profile time t_s [s]."""
    tau = t_s - S[S_PROF_T0]
    n = int(S[S_PROF_N])
    if n == 0 or tau >= S[S_PROF_DURATION]:
        return S[S_PROF_END], 0.0, 0.0, 3.0
    if tau <= 0.0:
        tau = 0.0
    k = 0
    while k + 1 < n and S[S_PIECES + (k + 1) * PIECE_SIZE + PC_T] <= tau:
        k += 1
    i = S_PIECES + k * PIECE_SIZE
    x, v, a, j = S[i + PC_X], S[i + PC_V], S[i + PC_A], S[i + PC_J]
    d = tau - S[i + PC_T]
    # Profile._advance
    return (x + v * d + 0.5 * a * d * d + j * d ** P[P_THREE] / 6.0, v + a * d + 0.5 * j * d * d,
            a + j * d, S[i + PC_SEG])


_sample = jitable(_sample)


def _idle(O, ph, omega, P):
    """CascadeController._idle into the commands of O."""
    O[O_CMD + C_VP1] = 0.0
    O[O_CMD + C_VA1] = 1.0
    O[O_CMD + C_VA2] = 0.0
    O[O_CMD + C_PPU] = 0.0
    O[O_CMD + C_BLOWER] = omega
    O[O_CMD + C_BRAKE] = P[P_HOLD_PRESSURE]
    if _is_fg(ph):
        O[O_CMD + C_VA1] = 0.0
        O[O_CMD + C_VA2] = 1.0


_idle = jitable(_idle)


def _keep_last(S, O):
    """``self.last = cmd``."""
    for c in range(N_CMD):
        S[S_LAST + c] = O[O_CMD + c]
    S[S_HAVE_LAST] = 1.0


_keep_last = jitable(_keep_last)


def _desired_force(t_s, x_ref, v_ref, a_ref, x, v, S, P):
    """CascadeController.desired_force: outer loop, eq. (1) with the wheels of eq. (5): the desired
    pressure force along the line [N]."""
    dt = 0.0 if math.isnan(S[S_T_CASC]) else _max(0.0, t_s - S[S_T_CASC])
    ev = v_ref - v
    a_fb = P[P_K_V] * ev + P[P_K_X] * (x_ref - x) + P[P_K_I] * S[S_INT]
    a_cmd = a_ref + a_fb
    lim = P[P_A_CMD_MAX]
    if -lim < a_cmd < lim:          # anti-windup
        S[S_INT] += ev * dt
    a_cmd = _min(_max(a_cmd, -lim), lim)
    jl = P[P_J_CMD_MAX]
    a_prev = S[S_A_CMD]
    if jl > 0.0 and not math.isnan(a_prev) and dt > 0.0:
        a_cmd = _min(_max(a_cmd, a_prev - jl * dt), a_prev + jl * dt)
    S[S_A_CMD] = a_cmd
    m = S[S_MASS]
    m_eff = m + P[P_M_WHEELS]
    th = math.tanh(v_ref / 0.05)
    seal = P[P_SEAL_COULOMB_N] * th + P[P_SEAL_VISCOUS_NSPM] * v
    drag = P[P_K_DRAG] * v * abs(v)
    tr = P[P_TRANSITION_M]
    grav = m * P[P_GRAVITY_MPS2] * (P[P_SIN_MAX] * smooth_box(
        x + v * P[P_GRADE_PREVIEW], P[P_RAMP_START_M], P[P_RAMP_END_M], tr))
    curve = P[P_MU] * m * v * abs(v) * (P[P_KAPPA_MAX] * smooth_box(
        x, P[P_CURVE_START_M], P[P_CURVE_END_M], tr))
    S[S_T_CASC] = t_s
    return m_eff * a_cmd + seal + drag + grav + curve


_desired_force = jitable(_desired_force)


def _blower_speed(m_des, dp_des, p_chamber, push, extra_pa, P):
    """CascadeController._blower_speed: eq. (18) inverted by bisection on omega [rad/s], against
    the rise plus the drops of Vp1 and two PPU valves (eq. (19))."""
    patm = P[P_PATM_PA]
    two = P[P_TWO]
    drops = (m_des / P[P_VP_K]) ** two + 2.0 * (m_des / P[P_PPU_K]) ** two
    rise = _max(_max(abs(p_chamber - patm), abs(dp_des)), 0.0) + drops + extra_pa
    rho = (patm + (rise if push else 0.0)) / P[P_RT]
    lo, hi = 0.0, P[P_OMEGA_MAX_RADPS]
    m_max, p_max, w_max, rho_b = (P[P_M_MAX_KGPS], P[P_P_MAX_PA], P[P_OMEGA_MAX_RADPS],
                                  P[P_RHO_BLOW_KGPM3])
    if blower_flow(rise, rho, hi, m_max, p_max, w_max, rho_b) <= m_des:
        return hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        f = blower_flow(rise, rho, mid, m_max, p_max, w_max, rho_b)
        if f < m_des:
            lo = mid
        else:
            hi = mid
    return hi


_blower_speed = jitable(_blower_speed)


def _cascade_step(t_s, ph, x_ref, v_ref, a_ref, x, v, p1al, p2al, p_dist, have_p_dist, S, P, O):
    """CascadeController.step: the commands into O[O_CMD + C_*]."""
    blower_mode = P[P_MODE] == 1.0
    omega_fixed = _min(P[P_BLOWER_SPEED], P[P_OMEGA_MAX_RADPS])
    if not math.isfinite(t_s + x + v + p1al + p2al + x_ref + v_ref + a_ref):
        if S[S_HAVE_LAST] != 0.0:
            for c in range(N_CMD):
                O[O_CMD + c] = S[S_LAST + c]
        else:
            _idle(O, ph, omega_fixed, P)
        return
    prev = int(S[S_PHASE])
    if ph != prev:
        if ph == PH_GF_PULL or ph == PH_FG_PULL or not _is_propel(prev):
            S[S_INT] = 0.0
            S[S_T_CASC] = math.nan
            S[S_A_CMD] = math.nan
        S[S_VENTED] = 0.0
        S[S_PHASE] = ph
    if not _is_propel(ph):
        S[S_T_CASC] = math.nan
        _idle(O, ph, omega_fixed, P)
        _keep_last(S, O)
        return
    d = 1.0 if (ph == PH_GF_PULL or ph == PH_GF_PUSH) else -1.0
    push = ph == PH_GF_PUSH or ph == PH_FG_PUSH
    if S[S_EST_OK] == 0.0 and abs(v) > P[P_MASS_AFTER]:
        S[S_EST_OK] = 1.0
        if math.isfinite(S[S_M_EST]):
            set_mass(S, P, S[S_M_EST])
    F_des = _desired_force(t_s, x_ref, v_ref, a_ref, x, v, S, P)
    A_al = P[P_PISTON_AREA_M2]
    dp_des = d * F_des / A_al                       # desired d * (p1al - p2al) [Pa]
    dp = d * (p1al - p2al)
    if math.isnan(S[S_DPP_T]):
        ddp_ff = 0.0
    else:
        dt = _max(1e-3, t_s - S[S_DPP_T])
        m_eff = S[S_MASS] + P[P_M_WHEELS]
        ddp_ff = d * m_eff * (a_ref - S[S_DPP_A]) / dt / A_al
    S[S_DPP_T] = t_s
    S[S_DPP_A] = a_ref
    r = ddp_ff + P[P_K_P] * (dp_des - dp)           # wanted d(dp)/dt [Pa/s]
    A = P[P_PIPE_AREA_M2]
    lmin = P[P_MIN_LENGTH_M]
    L1 = _max(x - P[P_PIPE_END_G_M], lmin)
    L2 = _max(P[P_PIPE_END_F_M] - x, lmin)
    if d > 0.0:
        L_b, p_b, L_a, p_a, va_behind, va_ahead = L1, p1al, L2, p2al, C_VA1, C_VA2
    else:
        L_b, p_b, L_a, p_a, va_behind, va_ahead = L2, p2al, L1, p1al, C_VA2, C_VA1
    s = _max(d * v, 0.0)
    k, RkT, patm = P[P_GAMMA], P[P_RKT], P[P_PATM_PA]
    O[O_CMD + C_VP1] = 0.0
    O[O_CMD + C_VA1] = 0.0
    O[O_CMD + C_VA2] = 0.0
    O[O_CMD + C_PPU] = 1.0 if push else 0.0
    O[O_CMD + C_BLOWER] = omega_fixed
    O[O_CMD + C_BRAKE] = 0.0
    if push:
        # eq. (12)/(14) for the chamber behind: the inflow that gives d p_b/dt = r
        m_des = (A * L_b * r + k * p_b * A * s) / RkT
        dp_valve = (p_dist if have_p_dist else p_b + 5000.0) - p_b
        if S[S_VENTED] == 0.0 and p_a >= patm - P[P_VENT_MARGIN]:
            S[S_VENTED] = 1.0
        O[O_CMD + va_ahead] = 1.0 if S[S_VENTED] != 0.0 else 0.0
        p_chamber = p_b
        dp_vent = p_b - patm
        vent_key = va_behind
    else:
        # pull: the outflow from the chamber ahead that gives d p_a/dt = -r
        m_des = (A * L_a * r + k * p_a * A * s) / RkT
        dp_valve = p_a - (p_dist if have_p_dist else p_a - 5000.0)
        O[O_CMD + va_behind] = 1.0
        p_chamber = p_a
        dp_vent = patm - p_a
        vent_key = va_ahead
    db = P[P_VENT_DEADBAND]
    if m_des < -db and dp_vent > 0.0:
        # valve law (19) inverted for the atmospheric valve
        u = (-m_des - db) / (P[P_VA_K] * math.sqrt(_dp_floor(dp_vent)))
        O[O_CMD + vent_key] = _max(O[O_CMD + vent_key], _min(u, 1.0))
    if blower_mode:
        O[O_CMD + C_VP1] = 1.0 if m_des > 0.0 else 0.0
        O[O_CMD + C_BLOWER] = _blower_speed(_max(m_des, 0.0), dp_des, p_chamber, push, 0.0, P)
    else:
        # valve law (19) inverted: u = m / (K_qm sqrt(|dp|))
        if m_des <= 0.0 or dp_valve <= 0.0:
            u = 0.0
        else:
            u = m_des / (P[P_VP_K] * math.sqrt(_dp_floor(dp_valve)))
        O[O_CMD + C_VP1] = _min(_max(u, 0.0), 1.0)
        if P[P_BLOWER_MARGIN] > 0.0:
            need = _blower_speed(_max(m_des, 0.0) + 2.0, dp_des, p_chamber, push,
                                 P[P_BLOWER_MARGIN], P)
            O[O_CMD + C_BLOWER] = _min(omega_fixed, _max(need, 0.3 * omega_fixed))
    # valve positioner resolution
    q = P[P_VALVE_STEP]
    if q > 0.0 and S[S_HAVE_LAST] != 0.0:
        for c in (C_VP1, C_VA1, C_VA2):
            old = S[S_LAST + c]
            new = O[O_CMD + c]
            if abs(new - old) < q and new != 0.0 and new != 1.0:
                O[O_CMD + c] = old
        old = S[S_LAST + C_BLOWER]
        if abs(O[O_CMD + C_BLOWER] - old) < q * P[P_OMEGA_MAX_RADPS]:
            O[O_CMD + C_BLOWER] = old
    _keep_last(S, O)


_cascade_step = jitable(_cascade_step)


def tick(t_s, ph, target_m, x, v, p1al, p2al, p_dist, have_p_dist, S, P, O):
    """TrajectoryController.update after its planning: the reference governor, the profile's
    sample and the cascade; the reference and the commands into O (module docstring).

    t_s [s]; ph: phase code; target_m: the set-point's target [m]; x [m], v [m/s], p1al, p2al
    [Pa]: measured; p_dist: measured p_0-1 [Pa] (used when have_p_dist, else the static estimate).
    """
    # _advance_clock
    tp = S[S_T_PREV]
    dt = 0.0 if math.isnan(tp) else _max(0.0, t_s - tp)
    S[S_T_PREV] = t_s
    if S[S_HAVE_PROFILE] != 0.0:
        lag = S[S_DIR] * (S[S_XR] - x)
        e0, e1 = P[P_GOV_LAG_M], P[P_GOV_SPAN_M]
        rate = 1.0 if lag <= e0 else _max(0.0, 1.0 - (lag - e0) / e1)
        S[S_TAU] += rate * dt
        xr, vr, ar, seg = _sample(S, P, S[S_TAU])
        S[S_XR] = xr
        tgt = S[S_PROF_TARGET]
    else:
        xr, vr, ar, seg, tgt = x, 0.0, 0.0, 3.0, target_m
    O[O_X_REF] = xr
    O[O_V_REF] = vr
    O[O_A_REF] = ar
    O[O_TARGET] = tgt
    O[O_SEGMENT] = seg
    _cascade_step(t_s, ph, xr, vr, ar, x, v, p1al, p2al, p_dist, have_p_dist, S, P, O)
    if _is_propel(ph):
        S[S_LAST_PPU] = O[O_CMD + C_PPU]
        O[O_OWNED] = OWN_PROPELLING
    elif ph == PH_WAITING:
        O[O_OWNED] = OWN_PROPELLING
    elif ph == PH_SAFE_STOP:
        O[O_OWNED] = OWN_NONE
    else:
        # braking / stopped / done: the PPU as it was at the end of the propulsion
        O[O_CMD + C_PPU] = S[S_LAST_PPU]
        if P[P_MODE] == 0.0:
            O[O_CMD + C_BLOWER] = P[P_BLOWER_SPEED]
        O[O_OWNED] = OWN_ALWAYS


tick = jitable(tick)


def step(t_s, ph, planned, I, S, P, O):
    """TrajectoryController.update on the inputs ``I`` (``I_*``): returns PLAN_REST or PLAN_STOP
    (state untouched) when the Python must plan first (then it calls again with ``planned``), else
    ticks (``tick``) and returns PLAN_NONE."""
    if I[I_MASS_NEW] != 0.0:
        I[I_MASS_NEW] = 0.0
        set_mass(S, P, I[I_MASS])
    target = I[I_TARGET]
    stop_now = I[I_STOP_NOW] != 0.0
    if not planned and _is_propel(ph):
        prev = S[S_TRAJ_PHASE]
        was_stop = S[S_STOP_NOW] != 0.0
        have = S[S_HAVE_PROFILE] != 0.0
        if (ph != prev and not _is_propel(prev)) or not have \
                or abs(S[S_PROF_TARGET] - target) > 1e-6 and not was_stop:
            if not stop_now:
                return PLAN_REST
        if stop_now and not was_stop and have:
            return PLAN_STOP
    S[S_STOP_NOW] = 1.0 if stop_now else 0.0
    S[S_TRAJ_PHASE] = ph
    tick(t_s, ph, target, I[I_X], I[I_V], I[I_P1], I[I_P2], I[I_PD], I[I_HAVE_PD] != 0.0, S, P, O)
    return PLAN_NONE


step = jit(step)


# -- the Python side --------------------------------------------------------------------------
class _CascadeView:
    """``ctl.cascade`` of the compiled controller: ``p`` (CascadeParams; setting it re-packs the
    parameter vector, live tuning), ``plant``, ``mass_kg`` (read only)."""

    __slots__ = ("_ctl",)

    def __init__(self, ctl):
        self._ctl = ctl

    @property
    def p(self) -> CascadeParams:
        return self._ctl._cascade_p

    @p.setter
    def p(self, params):
        self._ctl.set_cascade(params)

    @property
    def plant(self) -> AeromovelParams:
        return self._ctl.plant

    @property
    def mass_kg(self) -> float:
        return float(self._ctl._S[S_MASS])


#: the command keys in the order of ``C_*`` (TrajectoryController's), those owned by each
#: ``O_OWNED`` code, and each key's slot in the outputs
COMMAND_KEYS = OWNED_PROPELLING
OWNED_KEYS = {OWN_NONE: (), OWN_ALWAYS: OWNED_ALWAYS, OWN_PROPELLING: OWNED_PROPELLING}
COMMAND_SLOTS = {k: O_CMD + i for i, k in enumerate(COMMAND_KEYS)}
assert (COMMAND_SLOTS["vp1"], COMMAND_SLOTS["va1"], COMMAND_SLOTS["va2"], COMMAND_SLOTS["ppu_mode"],
        COMMAND_SLOTS["blower_speed_radps"], COMMAND_SLOTS["brake_pressure_pa"]) == \
    (O_CMD + C_VP1, O_CMD + C_VA1, O_CMD + C_VA2, O_CMD + C_PPU, O_CMD + C_BLOWER, O_CMD + C_BRAKE)
PPU_MODES = ("pull", "push")


def outputs_list(ref, cmd) -> list:
    """TrajectoryController.update's (reference, commands) as ``update_list``'s output vector
    (the node's one format; an absent command is 0)."""
    own = OWN_PROPELLING if "vp1" in cmd else OWN_ALWAYS if "ppu_mode" in cmd else OWN_NONE
    return [float(q) for q in ref] + [
        float(cmd.get("vp1", 0.0)), float(cmd.get("va1", 0.0)), float(cmd.get("va2", 0.0)),
        1.0 if cmd.get("ppu_mode") == "push" else 0.0, float(cmd.get("blower_speed_radps", 0.0)),
        float(cmd.get("brake_pressure_pa", 0.0)), float(own)]


def phase_code(phase) -> int:
    """The kernel's code of a trip phase string (``PHASE_CODES``; any other: PH_OTHER, or
    PH_OTHER_FG when it starts with "fg", all that TrajectoryController tells apart)."""
    ph = PHASE_CODES.get(phase) if type(phase) is str else None
    if ph is None:
        ph = PH_OTHER_FG if isinstance(phase, str) and phase.startswith("fg") else PH_OTHER
    return ph


class CompiledTrajectoryController:
    """TrajectoryController with its tick compiled (``tick``); the same arguments, the same
    ``update(t_s, phase, setpoint, meas) -> (reference, commands)`` and ``set_mass``. ``limits``
    (ProfileLimits, used from the next planned leg) and ``cascade.p`` (CascadeParams, from the next
    tick) may be set as on the Python controller."""

    def __init__(self, limits: ProfileLimits | None = None, cascade: CascadeParams | None = None,
                 plant=None, governor_m=(0.5, 1.5)):
        self.limits = limits if limits is not None else ProfileLimits()
        self.governor_m = (float(governor_m[0]), float(governor_m[1]))
        self.plant = plant if plant is not None else AeromovelParams()
        p = cascade if cascade is not None else CascadeParams()
        if not isinstance(p, CascadeParams):
            raise ParameterError("cascade", p, "a CascadeParams")
        self._cascade_p = p
        self._P = pack_params(p, self.plant, self.governor_m)
        self._S = initial_state(p.nominal_mass_kg)
        self._O = np.zeros(N_O)
        self.cascade = _CascadeView(self)
        self.profile = None
        #: the set-point and the measurements of the next tick (``I_*``; the node fills them)
        self.inputs = np.zeros(N_I)
        compiled = _jit.materialize(step)
        if _jit.ENABLED:
            _jit.say_compiling(step, "the trajectory controller", "3-5 s")
        # compiled (or loaded from numba's cache) now, not in the first tick, on scratch copies;
        # then called without the type dispatch (the types of tick_list's calls)
        self._step = _jit.entry_point(compiled, 0.0, PH_WAITING, False, self.inputs.copy(),
                                      self._S.copy(), self._P.copy(), self._O.copy())

    def set_cascade(self, params: CascadeParams):
        """New cascade parameters (live tuning): the parameter vector re-packed."""
        if not isinstance(params, CascadeParams):
            raise ParameterError("cascade", params, "a CascadeParams")
        self._P = pack_params(params, self.plant, self.governor_m)
        self._cascade_p = params

    def set_mass(self, m_kg):
        set_mass(self._S, self._P, float(m_kg))

    def _load_profile(self, prof, x_start, direction):
        S = self._S
        n = len(prof.pieces)
        if n > MAX_PIECES:
            raise ValueError(f"CompiledTrajectoryController: a profile of {n} pieces "
                             f"(at most {MAX_PIECES})")
        S[S_HAVE_PROFILE] = 1.0
        S[S_PROF_T0] = prof.t0_s
        S[S_PROF_TARGET] = prof.target_m
        S[S_PROF_DURATION] = prof.duration_s
        S[S_PROF_END] = prof.end_m
        S[S_PROF_N] = n
        for k, ((ts, x, v, a), (d, j, seg)) in enumerate(zip(prof._starts, prof.pieces)):
            i = S_PIECES + k * PIECE_SIZE
            S[i:i + PIECE_SIZE] = (ts, x, v, a, d, j, seg)
        S[S_TAU] = 0.0
        S[S_DIR] = direction
        S[S_XR] = x_start
        self.profile = prof

    def update_list(self, t_s, phase, setpoint, meas) -> list:
        """``update``'s results as the output vector ``O`` (a list): the reference at
        ``O_X_REF..O_SEGMENT``, every command at ``O_CMD + C_*`` (``ppu_mode`` 0 pull, 1 push) and
        which of them the controller owns in this phase at ``O_OWNED``."""
        I = self.inputs
        I[I_TARGET] = float(setpoint[0])
        I[I_STOP_NOW] = 1.0 if bool(setpoint[1]) else 0.0
        I[I_X] = float(meas["position_m"])
        I[I_V] = float(meas["speed_mps"])
        try:
            p1, p2 = float(meas["p1al_pa"]), float(meas["p2al_pa"])
        except (TypeError, ValueError, OverflowError):   # CascadeController.step: not ok
            p1 = p2 = math.nan
        I[I_P1] = p1
        I[I_P2] = p2
        pd = meas.get("ppu_distribution_pa")
        I[I_HAVE_PD] = 0.0 if pd is None else 1.0
        I[I_PD] = 0.0 if pd is None else float(pd)
        return self.tick_list(float(t_s), phase_code(phase))

    def tick_list(self, t_s: float, ph: int) -> list:
        """One tick at t_s [s] in phase code ``ph`` (``phase_code``) on ``inputs`` -> as
        ``update_list``. The planning, at a leg's start or a stop request, is Python's."""
        S, O = self._S, self._O
        plan = self._step(t_s, ph, False, self.inputs, S, self._P, O)
        if plan != PLAN_NONE:
            I = self.inputs
            if plan == PLAN_REST:
                x, target = I[I_X], I[I_TARGET]
                self._load_profile(plan_rest_to_rest(0.0, x, target, self.limits), x,
                                   1.0 if target >= x else -1.0)
            else:
                xr, vr, ar, _ = self.profile.sample(S[S_TAU])
                self._load_profile(plan_stop(0.0, xr, vr, ar, self.limits), xr,
                                   1.0 if vr >= 0.0 else -1.0)
            self._step(t_s, ph, True, self.inputs, S, self._P, O)
        return O.tolist()

    def update(self, t_s, phase, setpoint, meas):
        """As TrajectoryController.update: (reference list of 5 floats, commands dict)."""
        o = self.update_list(t_s, phase, setpoint, meas)
        cmd = {k: o[COMMAND_SLOTS[k]] for k in OWNED_KEYS[o[O_OWNED]]}
        if "ppu_mode" in cmd:
            cmd["ppu_mode"] = PPU_MODES[int(cmd["ppu_mode"])]
        return o[:5], cmd
