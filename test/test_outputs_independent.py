"""Every published topic of both twins against an independent computation of its quantity and unit
(issue 11 item 2; the table topic -> test is in docs/testing.md).

One full open-loop Aeromovel round trip (240 s, ~3 s of CPU) and one anti-stall run (10 s) on the local
backend, every message recorded. Each topic is then checked by something that does not go through
the code that produced it: a kinematic identity (speed integrates to position, acceleration
differentiates speed, rod speed integrates to rod position), the paper's equation evaluated here from
other published topics and the parameters (eq. 11 entrance pressures, eq. 18 blower flow, the shaft
power dp Q / eta from the published pressures and flow, the sylphon balance (9), the rod balance
(13)), the plant's integrator state read directly at the tick (which state variable is published),
the measurement chain's resolution and noise, or an absolute energy integrated here with Simpson's
rule. A topic carrying the wrong state variable, the wrong unit or a factor such as 1/eta inverted
fails one of these.
"""
import math
import os
from collections import defaultdict

import numpy as np
import pytest

from twin_runtime.graph import build_local

from aeromovel_twin import topics as T
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.sensors import SensorParams
from aeromovel_twin.control.trip_sequencer import PHASES
from aeromovel_twin.model.state import S
from aeromovel_twin.nodes import plant as plant_node
from aeromovel_twin.nodes import sensors as sensors_node
from aeromovel_twin.nodes import trip_sequencer as seq_node
from antistall_twin.model.params import AntistallParams
from antistall_twin.model.valve import ValveParams
from antistall_twin.nodes import topics as AT

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
AERO_GRAPH = os.path.join(ROOT, "config", "aeromovel.graph.yaml")
ANTI_GRAPH = os.path.join(ROOT, "config", "antistall.graph.yaml")
TICK_S = 0.05


def _data(msg):
    if hasattr(msg, "clock"):
        c = msg.clock
        return c.sec + 1e-9 * c.nanosec
    d = getattr(msg, "data", None)
    return list(d) if isinstance(d, (list, tuple)) or hasattr(d, "tolist") else d


class _Run:
    """Every message of a run: ``t[topic]`` (s) and ``v[topic]``; ``state[t_ns]`` the plant state
    at each tick (read from the node when it publishes its first main topic)."""

    def __init__(self, graph, duration_s, plant_name, first_topic, state_of):
        self.built = build_local(graph, log_stream=open(os.devnull, "w"))
        self.t = defaultdict(list)
        self.v = defaultdict(list)
        self.state = {}
        plant = self.built.instances[plant_name]

        def listen(topic, msg, t_ns):
            self.t[topic].append(t_ns * 1e-9)
            self.v[topic].append(_data(msg))
            if topic == first_topic:
                self.state[t_ns] = state_of(plant)
        self.built.graph.add_listener(listen)
        self.built.run(duration_s)
        self.summary = self.built.summary_result()

    def arr(self, topic):
        return np.asarray(self.t[topic]), np.asarray(self.v[topic], dtype=float)

    def at(self, topic, times):
        """Values of ``topic`` at the given times (each time must have been published)."""
        d = dict(zip(np.round(np.asarray(self.t[topic]) * 1e9).astype(np.int64), self.v[topic]))
        return np.asarray([d[int(round(t * 1e9))] for t in times], dtype=float)


@pytest.fixture(scope="module")
def aero():
    return _Run(AERO_GRAPH, 240.0, "aeromovel_plant", T.POSITION,
                lambda node: (list(node._x), node.u))


@pytest.fixture(scope="module")
def anti():
    return _Run(ANTI_GRAPH, 10.0, "antistall_plant", AT.COMMAND_PRESSURE,
                lambda node: list(node._good))


def _simpson(t, y):
    """Composite Simpson integral over equally spaced samples (an odd count; a last odd interval by
    the trapezoid): not the summary's trapezoidal sum."""
    n = len(t) - 1
    h = t[1] - t[0]
    m = n - (n % 2)
    s = h / 3.0 * (y[0] + 4.0 * y[1:m:2].sum() + 2.0 * y[2:m - 1:2].sum() + y[m])
    if m < n:
        s += 0.5 * h * (y[m] + y[n])
    return s


# --- Aeromovel: kinematics ---------------------------------------------------------------------

def test_position_and_speed_topics_are_the_plant_states_x_and_v(aero):
    t, x = aero.arr(T.POSITION)
    _, v = aero.arr(T.SPEED)
    states = [aero.state[int(round(ti * 1e9))][0] for ti in t]
    assert np.array_equal(x, [s[S.X] for s in states])
    assert np.array_equal(v, [s[S.V] for s in states])
    # the round trip: the vehicle goes to Fazenda (655 m) and back, in m and m/s
    assert 640.0 < x.max() < 670.0 and abs(x[-1]) < 2.0 and 12.0 < np.abs(v).max() < 20.0


def test_speed_topic_integrates_to_the_position_topic(aero):
    t, x = aero.arr(T.POSITION)
    _, v = aero.arr(T.SPEED)
    assert np.allclose(np.diff(t), TICK_S)
    x_int = x[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    # trapezoid error over 0.05 s ticks: O(dt^2 * jerk), a few cm over the 1.3 km round trip
    assert np.abs(x_int - x).max() < 0.05


def test_acceleration_topic_differentiates_the_speed_topic(aero):
    t, a = aero.arr(T.ACCELERATION)
    _, v = aero.arr(T.SPEED)
    dvdt = (v[2:] - v[:-2]) / (t[2:] - t[:-2])
    err = dvdt - a[1:-1]
    assert np.abs(a).max() > 0.8                       # m/s^2: the trip accelerates
    assert np.sqrt(np.mean(err ** 2)) < 0.02 * np.abs(a).max()
    assert np.median(np.abs(err)) < 1e-3


def test_wheel_speeds_are_the_wheel_states_and_roll_with_the_vehicle(aero):
    t, _ = aero.arr(T.SPEED)
    w = np.asarray(aero.v[T.WHEEL_SPEEDS], dtype=float)
    states = [aero.state[int(round(ti * 1e9))][0] for ti in t]
    assert np.array_equal(w[:, 0], [s[S.W1] for s in states])
    assert np.array_equal(w[:, 1], [s[S.W2] for s in states])
    _, v = aero.arr(T.SPEED)
    r = AeromovelParams().vehicle.wheel_radius_m
    released = np.array([s[S.PBR] < 1e3 for s in states])      # the brake cylinders' pressure
    moving = (np.abs(v) > 1.0) & released
    # the brake released: the wheels roll, w r = v within the creep (< 1 %)
    assert moving.sum() > 1500
    assert np.all(np.abs(w[moving, 0] * r - v[moving]) < 0.01 * np.abs(v[moving]))


# --- Aeromovel: pressures, blower ---------------------------------------------------------------

def test_pressure_topics_are_their_state_variables(aero):
    t, _ = aero.arr(T.P1AL)
    for topic, idx in ((T.P1AL, S.P1AL), (T.P2AL, S.P2AL)):
        tt, val = aero.arr(topic)
        assert np.array_equal(val, [aero.state[int(round(ti * 1e9))][0][idx] for ti in tt]), topic
    for topic, idx in ((T.PPU_OUTLET, S.P0), (T.PPU_INLET, S.PM1), (T.PPU_DISTRIBUTION, S.P01)):
        tt, val = aero.arr(topic)
        period = TICK_S if topic in plant_node.MAIN_TOPICS.values() else 0.2   # p0-1: every tick
        assert len(tt) == round(240.0 / period), topic
        assert np.array_equal(val, [aero.state[int(round(ti * 1e9))][0][idx] for ti in tt]), topic
    # absolute pressures in Pa: near one atmosphere, the blower's rise of a few kPa
    for topic in (T.P1AL, T.P2AL, T.PPU_OUTLET, T.PPU_INLET, T.PPU_DISTRIBUTION):
        _, val = aero.arr(topic)
        assert 8.0e4 < val.min() and val.max() < 1.3e5, topic
    _, p0 = aero.arr(T.PPU_OUTLET)
    _, pin = aero.arr(T.PPU_INLET)
    assert (p0 - pin).max() > 5e3


def test_entrance_pressures_follow_eq_11_13_from_the_published_face_pressures(aero):
    p = AeromovelParams()
    ch, gs = p.chambers, p.gas
    gain = ch.friction_factor / (2.0 * ch.hydraulic_diameter_m * gs.gas_constant_jpkgk * gs.temperature_k)
    t, p1 = aero.arr(T.P1)
    _, p2 = aero.arr(T.P2)
    x = aero.at(T.POSITION, t)
    v = aero.at(T.SPEED, t)
    p1al = aero.at(T.P1AL, t)
    p2al = aero.at(T.P2AL, t)
    d = x - p.line.ppu_m
    behind = d > 0.0         # the PPU junction behind the piston: chamber 1 carries the head loss
    p1_ref = np.where(behind, p1al * (1.0 + gain * d * v * np.abs(v)), p1al)
    p2_ref = np.where(behind, p2al, p2al * (1.0 + gain * d * v * np.abs(v)))
    assert np.allclose(p1, p1_ref, rtol=1e-12, atol=1e-6)
    assert np.allclose(p2, p2_ref, rtol=1e-12, atol=1e-6)
    assert np.abs(p1 - p1al).max() + np.abs(p2 - p2al).max() > 50.0     # the loss is not nil


def _blower_flow_eq18(dp, p0, omega, p):
    """Eq. (18) written out here (the fitted branch psi <= 0.95 only)."""
    b, gs = p.blower, p.gas
    rho_d = p0 / (gs.gas_constant_jpkgk * gs.temperature_k)
    s = omega / b.omega_max_radps
    psi = dp * b.reference_density_kgpm3 / (b.pressure_max_pa * rho_d) / s ** 2
    if psi > 0.9:
        return None, psi
    return rho_d / b.reference_density_kgpm3 * b.mass_flow_max_kgps * s * (
        0.2523 + math.sqrt(0.5618 - 0.5556 * psi)), psi


def test_blower_mass_flow_follows_eq_18_from_the_published_pressures_and_speed(aero):
    p = AeromovelParams()
    t, m = aero.arr(T.BLOWER_MASS_FLOW)
    p0 = aero.at(T.PPU_OUTLET, t)
    pin = aero.at(T.PPU_INLET, t)
    checked = 0
    _, w_topic = aero.arr(T.BLOWER_SPEED)
    assert np.array_equal(w_topic, [aero.state[int(round(ti * 1e9))][0][S.WBL] for ti in t])
    for ti, mi, a, b in zip(t, m, p0, pin):
        omega = aero.state[int(round(ti * 1e9))][0][S.WBL]     # the rotor's speed (a state)
        if omega < 10.0:
            continue
        ref, psi = _blower_flow_eq18(a - b, a, omega, p)
        if psi > 0.9:
            continue
        assert mi == pytest.approx(ref, rel=1e-6, abs=1e-6)
        checked += 1
    assert checked > 200 and m.max() > 5.0                  # kg/s: tens of kg/s at full speed


def test_blower_shaft_power_is_dp_times_volume_flow_over_efficiency(aero):
    """P = (p0 - p-1) m / (rho_d eta), rho_d = p0 / (R T): an absolute power in W from the
    published pressures and flow (efficiency applied the right way round)."""
    p = AeromovelParams()
    R, T_k, eta = p.gas.gas_constant_jpkgk, p.gas.temperature_k, p.blower.efficiency
    t, P = aero.arr(T.BLOWER_POWER)
    p0 = aero.at(T.PPU_OUTLET, t)
    pin = aero.at(T.PPU_INLET, t)
    m = aero.at(T.BLOWER_MASS_FLOW, t)
    dp = p0 - pin
    ref = np.where((dp > 0) & (m > 0), dp * m / (p0 / (R * T_k) * eta), 0.0)
    assert np.allclose(P, ref, rtol=1e-9, atol=1e-6)
    assert 1e5 < P.max() < 1e6          # W: a few hundred kW at full speed


def test_each_legs_blower_energy_is_the_integral_of_the_published_power(aero):
    t, P = aero.arr(T.BLOWER_POWER)
    legs = aero.summary["legs"]
    assert len(legs) == 2
    start = 0.0
    total = 0.0
    for leg in legs:
        sel = (t >= start - 1e-9) & (t <= leg["arrival_s"] + 1e-9)
        tt, pp = t[sel], P[sel]
        if start == 0.0:                 # the run starts at rest with the blower off: P(0) = 0
            tt, pp = np.concatenate(([0.0], tt)), np.concatenate(([0.0], pp))
        e_kwh = _simpson(tt, pp) / 3.6e6
        assert leg["blower_energy_kwh"] == pytest.approx(e_kwh, rel=0.01), leg
        total += leg["blower_energy_kwh"]
        start = leg["arrival_s"]
    assert 1.5 < total < 4.0      # kWh for the round trip


def test_brake_pressure_topic_is_the_cylinders_state_following_the_command(aero):
    """The brake cylinders' pressure (an actuator state) in Pa: it follows the command at most at
    the rate limit p_max / brake_rise_time_s, and reaches it when the command holds."""
    from aeromovel_twin import load_params
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = load_params(os.path.join(ROOT, "config", "porto_alegre.yaml"))
    t, pb = aero.arr(T.BRAKE_PRESSURE)
    assert np.array_equal(pb, [aero.state[int(round(ti * 1e9))][0][S.PBR] for ti in t])
    cmd = np.array([aero.state[int(round(ti * 1e9))][1].brake_pressure_pa for ti in t])
    rate = p.brake.max_pressure_pa / p.actuators.brake_rise_time_s
    assert np.abs(np.diff(pb) / np.diff(t)).max() <= rate * (1.0 + 1e-6)
    assert pb.max() == pytest.approx(9.4e6, rel=1e-6) and pb.min() >= -1.0
    settled = [i for i in range(15, len(t)) if np.all(cmd[i - 15:i + 1] == cmd[i])]   # 3 s held
    assert len(settled) > 500
    assert np.abs(pb[settled] - cmd[settled]).max() < 1.0


def test_actuator_topics_are_their_states(aero):
    """The valves' actual openings: their travel states held to the end stops (exactly, outside the
    stops' 0.1 % transition); the PPU's four valves follow the mode's pattern; the motor torque
    balances the blower's shaft power where the speed holds."""
    from aeromovel_twin.model.params import AeromovelParams as _P
    w = _P().actuators.valve_transition
    keys = {"vp1_position": S.ZVP1, "vp2_position": S.ZVP2, "va1_position": S.ZVA1,
            "va2_position": S.ZVA2}
    for key, idx in keys.items():
        t, val = aero.arr(T.VALVE_POSITIONS[key])
        z = np.array([aero.state[int(round(ti * 1e9))][0][idx] for ti in t])
        clear = (np.abs(z) > w) & (np.abs(z - 1.0) > w)
        assert np.array_equal(val[clear], np.clip(z, 0.0, 1.0)[clear]), key
        assert clear.mean() > 0.9 and 0.0 <= val.min() and val.max() <= 1.0
    t = np.asarray(aero.t[T.PPU_VALVE_POSITIONS])
    u = np.asarray(aero.v[T.PPU_VALVE_POSITIONS], dtype=float)
    z = np.array([[aero.state[int(round(ti * 1e9))][0][i] for i in (S.ZU1, S.ZU2, S.ZU3, S.ZU4)]
                  for ti in t])
    clear = np.all((np.abs(z) > w) & (np.abs(z - 1.0) > w), axis=1)
    assert np.array_equal(u[clear], np.clip(z, 0.0, 1.0)[clear])
    modes = [aero.state[int(round(ti * 1e9))][1].ppu_mode for ti in t]
    pattern = {"push": [1.0, 0.0, 0.0, 1.0], "pull": [0.0, 1.0, 1.0, 0.0]}
    steady = [i for i in range(20, len(t)) if len(set(modes[i - 20:i + 1])) == 1]   # 4 s in a mode
    assert len(steady) > 500
    assert all(list(u[i]) == pattern[modes[i]] for i in steady)
    tq, torque = aero.arr(T.BLOWER_TORQUE)
    _, speed = aero.arr(T.BLOWER_SPEED)
    power = aero.at(T.BLOWER_POWER, tq)
    hold = (np.abs(np.gradient(speed, tq)) < 1e-3) & (power > 1e4)
    assert hold.sum() > 300
    assert np.allclose(torque[hold] * speed[hold], power[hold], rtol=0.02)


def test_clock_status_and_phase_topics(aero):
    t, clk = aero.arr(T.CLOCK)
    assert np.allclose(clk, t) and np.allclose(np.diff(clk), TICK_S)
    assert set(aero.v[T.PLANT_STATUS]) == {"ok"}
    phases = aero.v[seq_node.PHASE_TOPIC]
    # the open-loop procedure of section 4.2, in order, on change
    seen = [ph for i, ph in enumerate(phases) if i == 0 or ph != phases[i - 1]]
    assert seen == [ph for ph in PHASES if ph in seen] and {"gf_pull", "fg_push", "done"} <= set(seen)
    # the sequencer's commands are in their units and ranges
    for key, (topic, _) in seq_node.COMMAND_TOPICS.items():
        vals = aero.v[topic]
        if key == "ppu_mode":
            assert set(vals) <= {"push", "pull", "push_pull", "off"}
        elif key == "blower_speed_radps":
            assert 0.0 <= min(vals) and max(vals) <= AeromovelParams().blower.omega_max_radps
        elif key == "brake_pressure_pa":
            assert 0.0 <= min(vals) and max(vals) <= AeromovelParams().brake.max_pressure_pa
        else:
            assert 0.0 <= min(vals) and max(vals) <= 1.0 and (max(vals) > 0.0 or key == "vp2"), key


def test_the_plant_applies_each_command_topic_held_over_the_next_tick(aero):
    """Zero-order hold: the input applied over (t - tick, t] is the last command published at or
    before t - tick (the sequencer acts after the plant's tick)."""
    ticks = sorted(aero.state)
    for key, (topic, _) in seq_node.COMMAND_TOPICS.items():
        tc = np.round(np.asarray(aero.t[topic]) * 1e9).astype(np.int64)
        vals = aero.v[topic]
        for t_ns in ticks[1:]:
            i = np.searchsorted(tc, t_ns - int(TICK_S * 1e9), side="right") - 1
            if i < 0:
                continue
            applied = getattr(aero.state[t_ns][1], key)
            assert applied == vals[i], (key, t_ns)


# --- Aeromovel: the measurement chain -------------------------------------------------------------

def test_measured_topics_equal_the_true_ones_within_resolution_and_noise(aero):
    sp = SensorParams()
    res, W = sp.pulse_resolution_m, sp.speed_window_s
    t, xm = aero.arr(T.MEASURED_POSITION)
    x = aero.at(T.POSITION, t)
    assert np.abs(xm - x).max() <= 0.5 * res + 1e-9             # nearest pulse
    _, vm = aero.arr(T.MEASURED_SPEED)
    _, am = aero.arr(T.MEASURED_ACCELERATION)
    m = int(round(W / sp.sample_period_s))
    # speed: the true displacement over the window / W, within one pulse at each end
    v_win = (x[m:] - x[:-m]) / W
    assert np.abs(vm[m:] - v_win).max() <= res / W + 1e-9
    # acceleration: the measured speed's difference over the window
    assert np.allclose(am[2 * m:], (vm[2 * m:] - vm[m:-m]) / W, atol=1e-9)
    for mt, tt in ((T.MEASURED_P1AL, T.P1AL), (T.MEASURED_P2AL, T.P2AL)):
        tm, pm = aero.arr(mt)
        e = pm - aero.at(tt, tm)
        assert np.abs(e).max() < 6.0 * sp.pressure_noise_std_pa, mt
        assert np.std(e) == pytest.approx(sp.pressure_noise_std_pa, rel=0.1), mt
        assert abs(np.mean(e)) < 0.2 * sp.pressure_noise_std_pa, mt
    # the PPU transmitter: the true p0-1 through its first-order lag (computed here, exactly
    # between the ticks' samples), plus its noise
    tm, pm = aero.arr(T.MEASURED_PPU_PRESSURE)
    tt, pt = aero.arr(T.PPU_DISTRIBUTION)
    g = -math.expm1(-TICK_S / sp.ppu_pressure_lag_s)
    lag = np.empty_like(pt)
    lag[0] = pt[0]
    for k in range(1, len(pt)):
        lag[k] = lag[k - 1] + g * (pt[k] - lag[k - 1])
    e = pm - np.interp(tm, tt, lag)
    sd = sp.ppu_pressure_noise_std_pa
    assert len(tm) > 4000 and np.abs(e).max() < 6.0 * sd
    assert np.std(e) == pytest.approx(sd, rel=0.1) and abs(np.mean(e)) < 0.2 * sd


def test_every_aeromovel_topic_published_is_checked_here(aero):
    checked = (set(plant_node.OUTPUT_TOPICS.values()) | set(sensors_node.MEASURED_TOPICS.values())
               | {T.WHEEL_SPEEDS, T.CLOCK, T.PLANT_STATUS, seq_node.PHASE_TOPIC, T.PPU_VALVE_POSITIONS}
               | {topic for topic, _ in seq_node.COMMAND_TOPICS.values()})
    published = set(aero.t)
    # the measured wheel speeds are the closed-loop graph's (test_aeromovel_closed_loop*.py)
    assert published - checked <= {sensors_node.MEASURED_WHEEL_SPEEDS}, published - checked


# --- anti-stall ----------------------------------------------------------------------------------

def test_antistall_plant_topics_are_its_states_and_the_flap_follows_eq_9(anti):
    p = AntistallParams()
    t, pC = anti.arr(AT.COMMAND_PRESSURE)
    states = [anti.state[int(round(ti * 1e9))] for ti in t]
    for topic, i in ((AT.COMMAND_PRESSURE, 0), (AT.CHAMBER_A_PRESSURE, 1), (AT.CHAMBER_B_PRESSURE, 2),
                     (AT.ROD_POSITION, 3), (AT.ROD_SPEED, 4)):
        assert np.array_equal(anti.at(topic, t), [s[i] for s in states]), topic
    pA, pB = anti.at(AT.CHAMBER_A_PRESSURE, t), anti.at(AT.CHAMBER_B_PRESSURE, t)
    pH = anti.v[AT.AMBIENT_PRESSURE][-1]
    xf = anti.at(AT.FLAP_POSITION, t)
    assert np.allclose(xf, (p.S_B * (pB - pH) - p.S_A * (pA - pH)) / p.k_s, rtol=1e-12, atol=1e-15)
    # absolute pressures: p_H < p_B < p_C < p2*
    p2 = np.asarray(anti.v[AT.P2_TOTAL]).max()
    assert np.all(pH < pB) and np.all(pB < pC) and np.all(pC < p2 + 1.0)


def test_antistall_rod_speed_integrates_to_the_rod_position(anti):
    t, y = anti.arr(AT.ROD_POSITION)
    _, v = anti.arr(AT.ROD_SPEED)
    y_int = y[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    assert np.ptp(y) > 1e-3                                  # m: the rod travels mm
    assert np.abs(y_int - y).max() < 0.02 * np.ptp(y)


def test_antistall_rod_force_balance_eq_13_from_the_published_pressures(anti):
    """m1 dv/dt = S_C (p_C - p_H) - F0 - k_el y - xi v (+ stops): with the published p_C, y, v
    the residual is the (small) inertia term."""
    p = AntistallParams()
    t, pC = anti.arr(AT.COMMAND_PRESSURE)
    y, v = anti.at(AT.ROD_POSITION, t), anti.at(AT.ROD_SPEED, t)
    pH = anti.v[AT.AMBIENT_PRESSURE][-1]
    inside = (y > 0.0) & (y < p.y_max)
    f = p.S_C * (pC - pH) - p.F0 - p.k_el * y - p.xi * v
    dvdt = np.gradient(v, t)
    scale = p.S_C * np.abs(pC - pH).max()
    assert np.abs(f[inside] - p.m1 * dvdt[inside]).max() < 0.02 * scale


def test_antistall_valve_topics_follow_the_valve_and_compressor_map(anti):
    vp = ValveParams()
    t, h = anti.arr(AT.VALVE_OPENING)
    y = np.asarray(anti.v[AT.ROD_POSITION])[-len(t):]
    p2 = np.interp(t, *anti.arr(AT.P2_TOTAL))
    pH = anti.v[AT.AMBIENT_PRESSURE][-1]
    h_ref = np.clip((y - vp.y_crack) / (vp.y_full - vp.y_crack), 0.0, 1.0)
    assert np.allclose(h, h_ref, atol=1e-12) and h.max() > 0.1
    M0 = vp.M_design / vp.p2_design * p2
    Ma = anti.at(AT.MASS_FLOW, t)
    mb = anti.at(AT.BLEED_MASS_FLOW, t)
    assert np.allclose(Ma - mb, M0, rtol=1e-9)                   # the core swallows K_t p2*
    assert np.allclose(mb, h * vp.b_max * Ma, rtol=1e-9)
    assert np.all(mb <= 0.03 * Ma + 1e-12)                       # paper sec. 2: at most 3 %
    pi = anti.at(AT.PRESSURE_RATIO, t)
    assert np.allclose(pi, p2 / pH, rtol=1e-12)
    pis_d = vp.p2_design / 101325.0 * (1.0 + vp.SM_design)
    sm = anti.at(AT.STALL_MARGIN, t)
    assert np.allclose(sm, (1.0 + (pis_d - 1.0) * (Ma / vp.M_design) ** vp.n_s) / pi - 1.0, rtol=1e-9)
    sm0 = (1.0 + (pis_d - 1.0) * (M0 / vp.M_design) ** vp.n_s) / pi - 1.0
    assert np.allclose(anti.at(AT.STALL_MARGIN_GAIN, t), sm - sm0, rtol=1e-9, atol=1e-12)


def test_every_antistall_topic_published_is_checked_here(anti):
    checked = (set(AT.PLANT_OUTPUTS.values()) | set(AT.VALVE_OUTPUTS.values())
               | {AT.P2_TOTAL, AT.AMBIENT_PRESSURE, AT.CLOCK})
    assert set(anti.t) == checked
    t, clk = anti.arr(AT.CLOCK)
    assert np.allclose(clk, t)
    assert anti.v[AT.AMBIENT_PRESSURE][-1] == pytest.approx(101325.0)
