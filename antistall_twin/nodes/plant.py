"""antistall_plant: the non-linear command-system model (1)-(13) in sim time; the twin's clock source."""
import math
from dataclasses import dataclass

from numpy.linalg import LinAlgError
from twin_runtime.clock import ClockParams, ClockSource
from twin_runtime.msg import Float64
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params
from twin_spec import param

from antistall_twin.model.nonlinear import rhs, outputs
from antistall_twin.model.params import DEFAULTS, AntistallParams, ParameterError
from antistall_twin.model.steady import steady_state
from twin_numerics.stepper import ZohStepper
from . import topics

__all__ = ["AntistallPlantNode", "main", "NODE_DEFAULTS", "INPUT_LIMITS"]


@dataclass(frozen=True)
class PlantNodeParams(ClockParams):
    """The node's own parameters: the clock source's (tick_s, real_time_factor) and

    rtol: relative tolerance of the ZohStepper [-].
    """

    tick_s: float = param(0.01, 1e-4, 1.0, lo_open=False, unit="s",
                          description="integration period and period of /clock [s]")
    rtol: float = param(1e-6, 1e-10, 1e-2, lo_open=False,
                        description="relative tolerance of the ZohStepper [-]")


NODE_DEFAULTS = PlantNodeParams().to_dict()
#: accepted input ranges [Pa abs]: values outside are clamped (warning), non-finite ones rejected
INPUT_LIMITS = {"p2": (2.0e4, 5.0e6), "p_H": (1.0e4, 2.0e5)}
#: relative difference of the plant's operating_point from the input it receives that is told [-]
START_MISMATCH = 0.005
ATOL = [1.0, 1.0, 1.0, 1e-7, 1e-6]       # Pa, Pa, Pa, m, m/s


class AntistallPlantNode:
    """Anti-stall plant: nozzle-flap distributor, two-sylphon sensor and actuator (eqs. 1-13); publishes /clock.

    Parameters (``antistall_plant`` in config/antistall.yaml): every key of ``AntistallParams``
    (dotted, e.g. ``actuator.S_C``), ``tick_s`` [s], ``real_time_factor`` [-], ``rtol`` [-].
    Starts at the steady state of the inputs received before its first tick (the compressor's
    p2*(0) and p_H), else of (operating_point.p2_0, operating_point.pH_0); an operating point
    set more than 0.5 % off the inputs is told once (warning). Each tick
    integrates the model with twin_numerics' ZohStepper to t + tick_s with the inputs held, then
    publishes /clock, p_C, p_A, p_B [Pa abs], x, y [m] and dy/dt [m/s]. Inputs out of range are
    clamped and non-finite ones rejected (previous value kept), with a warning.
    """

    def __init__(self, node):
        self.node = node
        self._warn = WarningThrottle(node)
        values = declare_params(node, [AntistallParams(), PlantNodeParams()],
                                on_change=self._on_parameter)
        own = PlantNodeParams(**{k: values.pop(k) for k in NODE_DEFAULTS})
        tick = own.tick_s
        self.rtol = own.rtol
        self.p = AntistallParams.from_dict(values)
        try:
            ss = steady_state(self.p)
        except Exception as e:  # noqa: BLE001 - a parameter set without a steady state
            raise ParameterError("operating_point.p2_0", self.p.p2_0,
                                 f"a value with a steady state p_H < p_B < p_C < p2* ({e})") from None
        self.u = [ss.u0[0], ss.u0[1]]
        #: the inputs the plant's start is the steady state of (its operating point until the
        #: first tick, then the inputs held there: see _start_at_inputs)
        self.u_start = (ss.u0[0], ss.u0[1])
        self._received = [False, False]
        self._mismatch_told = [False, False]
        self.tick_ns = int(round(tick * 1e9))
        self.t_ns = 0
        self._new_stepper(list(ss.x0), 0.0)
        self._good = list(ss.x0)
        self._failures = 0
        self._pubs = {k: node.create_publisher(Float64, t, 10) for k, t in topics.PLANT_OUTPUTS.items()}
        node.create_subscription(Float64, topics.P2_TOTAL, lambda m: self._set_input(0, "p2", m), 10)
        node.create_subscription(Float64, topics.AMBIENT_PRESSURE,
                                 lambda m: self._set_input(1, "p_H", m), 10)
        # last: /clock, the pacing and (under ros2 launch) the lockstep handshake
        self.clock = ClockSource(node, tick, self._step, own.real_time_factor)

    def _on_parameter(self, name, value):
        """Tunable parameters on a running node (twin_runtime.params.declare_params' hook)."""
        if name == "real_time_factor":
            self.clock.set_real_time_factor(value)

    def _new_stepper(self, x0, t0):
        self.stepper = ZohStepper(rhs, t0, x0, self.p, rtol=self.rtol, atol=ATOL, autonomous=True,
                                  h_max=self.tick_ns * 1e-9, state_as="list")

    def _set_input(self, i, name, msg):
        v = msg.data
        topic = topics.P2_TOTAL if i == 0 else topics.AMBIENT_PRESSURE
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            self._warn.warning(topic, f"{topic}: {v!r} rejected (not finite); keeping "
                                      f"{self.u[i]:g} Pa")
            return
        lo, hi = INPUT_LIMITS[name]
        if v < lo or v > hi:
            c = min(max(v, lo), hi)
            self._warn.warning(topic, f"{topic}: {v:g} Pa outside [{lo:g}, {hi:g}] Pa; clamped to "
                                      f"{c:g} Pa")
            v = c
        self.u[i] = float(v)
        if not self._received[i]:
            self._received[i] = True
            if self.t_ns > 0:        # first received after the start (ros2 launch, late publisher)
                self._check_start(i)

    def _start_at_inputs(self):
        """Before the first integration step: start at the steady state of the inputs received
        by then (the compressor's t = 0 publication), so that the graph has ONE operating point
        (the compressor's p2*(0) and p_H); operating_point.{p2_0, pH_0} is the start only when no
        input is there yet. An operating point set to another value draws one warning per input
        (docs/model-notes.md (anti-stall), "One operating point for the graph")."""
        u = (self.u[0], self.u[1])
        if any(self._received) and u != self.u_start:
            try:
                ss = steady_state(self.p, u[0], u[1])
            except Exception:  # noqa: BLE001 - no steady state there: keep the operating point
                ss = None
            if ss is not None:
                self.u_start = u
                self._new_stepper(list(ss.x0), 0.0)
                self._good = list(ss.x0)
        for i in (0, 1):
            if self._received[i]:
                self._check_start(i)

    def _check_start(self, i):
        """One warning when the plant's operating_point differs from the input it receives by more
        than START_MISMATCH and either (input first received after the first tick) the run starts
        off its steady state, or the plant started at the input while its operating_point was set
        to another value than its default (a parameter that then has no effect on the run; the
        default one is simply replaced by what the compressor publishes, silently)."""
        if self._mismatch_told[i]:
            return
        key, name, node, topic = (("p2_0", "p2*", "p2_0 (or the programme's value at t = 0)",
                                   topics.P2_TOTAL) if i == 0 else
                                  ("pH_0", "p_H", "p_H", topics.AMBIENT_PRESSURE))
        own = self.p.p2_0 if i == 0 else self.p.pH_0
        default = DEFAULTS.p2_0 if i == 0 else DEFAULTS.pH_0
        got = self.u[i]
        if abs(got - own) <= START_MISMATCH * abs(got):
            return
        started_there = abs(self.u_start[i] - got) <= START_MISMATCH * abs(got)
        if started_there and own == default:
            return
        self._mismatch_told[i] = True
        if started_there:
            what = (f"the plant starts at the steady state of the inputs it receives (p2* = "
                    f"{self.u_start[0]:g} Pa, p_H = {self.u_start[1]:g} Pa); operating_point.{key} "
                    f"has no effect on this run: set antistall_compressor.{node} to move it")
        else:
            what = (f"the run starts off its steady state (at the one of {self.u_start[i]:g} Pa); "
                    f"set both (antistall_compressor.{node} and antistall_plant."
                    f"operating_point.{key}) to the same value")
        self.node.get_logger().warning(
            f"the plant's operating_point.{key} = {own:g} Pa is not the {name} the compressor "
            f"publishes on {topic} ({got:g} Pa): {what}")

    def _step(self, t_next):
        """One tick (ClockSource): integrate to t_next [ns], publish the outputs."""
        if self.t_ns == 0:
            self._start_at_inputs()
        u = (self.u[0], self.u[1])
        try:
            x = self.stepper.advance(t_next * 1e-9, u)
            if not all(map(math.isfinite, x)):
                raise FloatingPointError("non-finite state")
            self._good = [float(v) for v in x]
        except (ArithmeticError, LinAlgError, RuntimeError) as e:
            self._warn.error("plant integration failed", f"plant integration failed at t = "
                             f"{t_next * 1e-9:.3f} s ({e}); holding the last good state")
            self._failures += 1
            self._new_stepper(self._good, t_next * 1e-9)
        self.t_ns = t_next
        x = self._good
        pC, pA, pB, xf, y = outputs(x, u, self.p)
        for key, val in (("p_C", pC), ("p_A", pA), ("p_B", pB), ("x", xf), ("y", y), ("v", x[4])):
            self._pubs[key].publish(Float64(data=float(val)))


def main(args=None):
    run_node(AntistallPlantNode, "antistall_plant", args)
