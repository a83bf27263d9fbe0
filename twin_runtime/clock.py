"""The clock source of a graph (the plant node): ``/clock`` with the clock QoS, steady-clock pacing,
and the lockstep handshake under ROS.

One helper for both plant nodes::

    self.clock = ClockSource(node, tick_s, self._step, real_time_factor)

``step(t_ns)`` advances the model to ``t_ns`` (the end of the tick) and publishes its outputs; the
clock source then publishes ``/clock = t_ns``. Outputs go out before the clock, so that a node whose
sim-time timer fires on that ``/clock`` already has the tick's outputs.

Local backend: a timer of ``tick_s`` in sim time (the executor paces the run itself).

rclpy backend (docs/architecture.md, "Time"):

* ``/clock`` has the clock QoS of rclcpp's ``ClockQoS`` and Gazebo: keep last 1, best effort;
* the ticks are paced on a STEADY clock at ``tick_s / real_time_factor`` wall seconds, never on the
  clock the node publishes (``use_sim_time:=true`` on the plant is harmless);
  ``real_time_factor = 0`` is "as fast as possible" (lockstep only);
* lockstep (launch argument ``lockstep:=true``, the default of the launch files): the launch file
  gives the clock source the participants the graph file declares (``lockstep_role: clock``,
  ``lockstep_peers``). The participants form a chain in graph order (:class:`LockstepGate`, run by
  the backend around each participant, :func:`spin_lockstep`): the first takes tick k from the
  clock source's tick message (``/twin_lockstep/tick``), each other one from the acknowledgement
  of the one before it on ``/twin_lockstep/<node>``, and tick k+1 is stepped once the last one has
  acknowledged k, or after ``lockstep_timeout_s`` of wall time (logged as a warning and counted in
  ``timeouts``). Each hand-off carries, per topic, how many messages the graph has published on
  it (twin_runtime.lockstep_traffic): a node acts on a tick only once its subscriptions have
  received that many, waiting on its executor (at most ``lockstep_timeout_s``, then an error
  naming the topic and the count), so a message DDS delivers after the hand-off is still of its
  tick. The clock source starts when every participant is ready (its required inputs matched:
  the graph file's ``lockstep_optional`` inputs are not waited for) and its own required inputs
  have publishers, at most ``lockstep_start_timeout_s`` for those, saying what it waits for; a
  participant whose node was in the graph and left before it was ready ends the wait at once
  (one error line, the process exits 1), one that never comes after
  ``PARTICIPANT_START_TIMEOUT_S``. At
  ``duration_s`` (the launch argument ``duration``) it ends the run (:meth:`ClockSource._finish`).
* ``composed:=true`` (every node in one process): :func:`run_composed` schedules the same order
  without acknowledgements.
* on every rclpy path a run slower than the requested ``real_time_factor`` is said, with the
  ticks behind (:class:`twin_runtime.pacing.PaceMonitor`, fed by :meth:`ClockSource._tick`); a
  participant that leaves the graph mid-run is named by the clock source with the sim time.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional

from twin_spec import Section, param

from .lockstep_traffic import ACK_PREFIX, TICK_TOPIC, Handoff, Inbox, Traffic, take_waiting
from .msg import Clock, String, Time

__all__ = ["ClockSource", "ClockParams", "LockstepConfig", "LockstepGate", "clock_qos",
           "ACK_PREFIX", "lockstep_config_of"]

CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class ClockParams(Section):
    """The clock source's own parameters (the plant nodes' ``tick_s`` and ``real_time_factor``).

    tick_s: integration period and period of /clock [s].
    real_time_factor: simulated seconds per wall second when the node paces the run on rclpy
        (0 = as fast as possible, lockstep only; ignored on the local backend) [-].
    """

    tick_s: float = param(0.05, 1e-4, 1.0, lo_open=False, unit="s",
                          description="integration period and period of /clock [s]")
    real_time_factor: float = param(1.0, 0.0, 1e6, lo_open=False, tunable=True,
                                    description="simulated seconds per wall second on rclpy, "
                                                "0 = as fast as possible (lockstep only) [-]")


#: the longest the start waits for a subscription's publisher (DDS discovery: well under a second
#: on one machine; the participants' own start-up is waited for apart, see ClockSource) [s]
START_TIMEOUT_S = 5.0
#: a participant whose process has not announced itself by then has failed to start [s]
PARTICIPANT_START_TIMEOUT_S = 60.0
#: what the start waits for is logged every START_LOG_S [s]
START_LOG_S = 2.0
#: while the start waits, the graph's node names are looked at every GONE_CHECK_S: a participant
#: seen there and gone before it was ready ends the wait at once [s]
GONE_CHECK_S = 0.1

@dataclass
class LockstepConfig:
    """What the launch file tells a node about lockstep and the run (parameters ``lockstep_role``,
    ``lockstep_peers``, ``lockstep_optional``, ``lockstep_timeout_s``,
    ``lockstep_start_timeout_s``, ``duration_s``)."""

    role: str = ""                 # "clock", "participant" or "" (off)
    peers: List[str] = None        # clock: every participant; participant: those before it
    #: subscribed topics that do not hold the start (the graph file's ``lockstep_optional``:
    #: inputs nothing in the graph publishes, such as stop requests and re-arm commands)
    optional: List[str] = None
    timeout_s: float = 5.0
    start_timeout_s: float = START_TIMEOUT_S
    #: the clock source ends the run after the tick that reaches it (0: runs on)
    duration_s: float = 0.0
    #: every node of the graph in this process (``composed:=true``): the backend schedules the
    #: ticks itself (:func:`run_composed`), no acknowledgement topics
    composed: bool = False

    @property
    def enabled(self) -> bool:
        return self.role in ("clock", "participant")


def _names(value) -> List[str]:
    return [p for p in (value.split(",") if isinstance(value, str) else list(value or ())) if p]


def lockstep_config_of(node) -> LockstepConfig:
    """The node's lockstep configuration from its parameter overrides (rclpy), or off."""
    ov = getattr(node, "_parameter_overrides", None)
    if not isinstance(ov, dict):
        return LockstepConfig()

    def get(name, default):
        p = ov.get(name)
        return default if p is None else p.value

    return LockstepConfig(role=str(get("lockstep_role", "")),
                          peers=_names(get("lockstep_peers", "")),
                          optional=_names(get("lockstep_optional", "")),
                          timeout_s=float(get("lockstep_timeout_s", 5.0)),
                          start_timeout_s=float(get("lockstep_start_timeout_s", START_TIMEOUT_S)),
                          duration_s=float(get("duration_s", 0.0)),
                          composed=bool(get("lockstep_composed", False)))


def _unmatched_inputs(node, optional) -> List[str]:
    """The node's subscriptions that hold the start: no publisher matched yet, not /clock, not a
    lockstep acknowledgement, not an optional input."""
    skip = set(optional or ())
    return [s.topic_name for s in node.subscriptions
            if s.topic_name != CLOCK_TOPIC and not s.topic_name.startswith(ACK_PREFIX)
            and s.topic_name not in skip and s.get_publisher_count() == 0]


#: the clock sources built in this process with ``lockstep_composed`` (run_composed drives them)
COMPOSED_CLOCKS: List["ClockSource"] = []

#: a tick waited for this long checks whether a late participant has left the graph [s]
DEPARTED_CHECK_S = 0.5


def _departed(log, name: str, sub, say: bool = True) -> bool:
    """True (and a warning, unless ``say`` is false) when participant ``name``'s acknowledgement
    topic has no publisher any more: its process ended or was killed, and DDS noticed."""
    if sub.get_publisher_count() > 0:
        return False
    if say:
        log.warning(f"lockstep: participant '{name}' has left the graph (no publisher on "
                    f"{ACK_PREFIX}{name}); going on without it")
    return True


#: during the run the clock source looks this often whether a participant's node has left [s]
LEFT_CHECK_S = 0.5


def ack_qos():
    """The acknowledgements: reliable, keep last 1, transient local (a participant that moves
    back along the chain, past one that left, gets the last acknowledgement at once)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def clock_qos():
    """rclcpp's ClockQoS: keep last 1, best effort, volatile."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT)


def _is_rclpy(node) -> bool:
    return any(c.__module__.startswith("rclpy") for c in type(node).__mro__)


def _clock_msg(t_ns: int) -> Clock:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Clock(clock=Time(sec=sec, nanosec=nsec))


def _take_time_source(node):
    """The node's rclpy TimeSource (or None) without its /clock subscription: the backend sets
    the node's time itself (``_set_time``)."""
    ts = getattr(node, "_time_source", None)
    if ts is not None and ts._clock_sub is not None:
        node.destroy_subscription(ts._clock_sub)
        ts._clock_sub = None
    return ts


def _set_time(ts, t_ns: int) -> None:
    """The node's ROS time to ``t_ns`` (what TimeSource.clock_callback does on a /clock)."""
    if ts is not None:
        ts.clock_callback(_clock_msg(t_ns))


class ClockSource:
    """Drives ``step(t_ns)`` every tick and publishes ``/clock``; see the module docstring.

    Attributes: ``t_ns`` (sim time reached), ``ticks``, ``timeouts`` (lockstep ticks that went on
    without every acknowledgement), ``real_time_factor`` (tunable: :meth:`set_real_time_factor`).
    """

    #: the tick's hand-off (multi-process lockstep only)
    _handoff_pub = None

    def __init__(self, node, tick_s: float, step: Callable[[int], None],
                 real_time_factor: float = 1.0):
        self.node = node
        self.tick_ns = int(round(float(tick_s) * 1e9))
        self.step = step
        self.t_ns = 0
        self.ticks = 0
        self.timeouts = 0
        self.real_time_factor = float(real_time_factor)
        self._log = node.get_logger()
        self._rclpy = _is_rclpy(node)
        if not self._rclpy:
            self._pub = node.create_publisher(Clock, CLOCK_TOPIC, 1)
            node.create_timer(tick_s, self._tick)
            return
        from rclpy.clock import Clock as RosClock, ClockType
        from .pacing import PaceMonitor
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        #: the requested real_time_factor kept or not (twin_runtime.pacing), every path's ticks
        self.pace_monitor = PaceMonitor(self.tick_ns, self._log.warning)
        self._pub = node.create_publisher(Clock, CLOCK_TOPIC, clock_qos())
        self.lockstep = lockstep_config_of(node)
        self._end_ns = (int(round(self.lockstep.duration_s * 1e9))
                        if self.lockstep.duration_s > 0 else None)
        self.ended = False
        if self.lockstep.role == "clock" and self.lockstep.composed:
            # run_composed calls _tick and paces; the node only keeps its publisher
            self._pace = None
            self._waiting = self._started = False
            COMPOSED_CLOCKS.append(self)
        elif self.lockstep.role == "clock" and self.lockstep.peers:
            self._acked: Dict[str, int] = {p: -1 for p in self.lockstep.peers}
            self._ack_subs = {p: node.create_subscription(String, ACK_PREFIX + p,
                                                          self._ack_callback(p), ack_qos())
                              for p in self.lockstep.peers}
            self._handoff_pub = node.create_publisher(String, TICK_TOPIC, ack_qos())
            self._chain = list(self.lockstep.peers)
            self._started = False
            self._waiting = False
            self._due = False
            self._t_wait0 = 0.0
            # the message count (twin_runtime.lockstep_traffic), from the start on
            self._traffic = self._inbox = None
            self._start_ns = 0
            self._totals: Dict[str, int] = {}
            #: steps whose announced inputs were not all there with the last acknowledgement
            self.late_ticks = 0
            self._inputs_since = None       # waiting for announced inputs since (monotonic)
            self._start_wall = _time.monotonic()
            self._all_ready_wall = None
            self._start_logged = self._start_wall
            self._seen = set()              # participants whose node was seen in the graph
            self._left = set()              # participants said to have left during the run
            self._gone_checked = self._start_wall
            self._guard = node.create_guard_condition(self._advance)
            self._poll = node.create_timer(0.01, self._lockstep_poll, clock=self._steady)
            self._pace = None
            if self.real_time_factor > 0:
                self._pace = node.create_timer(self.tick_ns * 1e-9 / self.real_time_factor,
                                               self._lockstep_paced, clock=self._steady)
        else:
            self.lockstep = LockstepConfig(duration_s=self.lockstep.duration_s)
            if self.real_time_factor <= 0:
                from .params import ParameterError
                raise ParameterError(node=node.get_name(), key="real_time_factor",
                                     value=self.real_time_factor,
                                     accepted="> 0 without lockstep (0 = as fast as possible "
                                              "needs lockstep:=true)", has_value=True)
            self._pace = node.create_timer(self.tick_ns * 1e-9 / self.real_time_factor,
                                           self._tick_paced, clock=self._steady)

    # -- one tick ---------------------------------------------------------------------------
    def _tick(self) -> None:
        t_next = self.t_ns + self.tick_ns
        self.step(t_next)
        self.t_ns = t_next
        self.ticks += 1
        if self._rclpy:
            self.pace_monitor.tick(t_next, self.real_time_factor)
        self._pub.publish(_clock_msg(t_next))
        if self._handoff_pub is not None:       # multi-process lockstep: the tick's hand-off
            self._totals = self._traffic.end(self._totals)
            self._handoff_pub.publish(String(data=Handoff(t_next, self._start_ns,
                                                          self._totals).text()))

    def _tick_paced(self) -> None:
        """rclpy without lockstep: one tick per pacing period, the end at the duration."""
        if self.ended:
            return
        self._tick()
        if self._end_ns is not None and self.t_ns >= self._end_ns:
            self._finish()

    def _finish(self) -> None:
        """The graph's duration is reached (and, in lockstep, every participant acknowledged its
        last tick, so the recorder has written it): stop ticking and end this process; the launch
        file ends the launch when the clock source exits."""
        self.ended = True
        if self._pace is not None:
            self._pace.cancel()
        self._log.info(f"graph duration {self._end_ns * 1e-9:g} s reached after {self.ticks} "
                       f"ticks; ending")
        if getattr(self, "late_ticks", 0):
            self._log.info(f"lockstep: {self.late_ticks} of {self.ticks} steps waited for inputs "
                           "DDS delivered after their hand-off")
        from .stop import request_stop
        request_stop("graph duration reached")

    def set_real_time_factor(self, rtf: float) -> None:
        """The tunable ``real_time_factor`` (rclpy: re-times the steady pacing timer)."""
        rtf = float(rtf)
        if self._rclpy and rtf <= 0 and not self.lockstep.enabled:
            raise ValueError("real_time_factor 0 (as fast as possible) needs lockstep")
        self.real_time_factor = rtf
        if not self._rclpy:
            return
        if self.lockstep.composed:
            return                  # run_composed reads real_time_factor every tick
        if self._pace is not None:
            self._pace.cancel()
            self.node.destroy_timer(self._pace)
            self._pace = None
        cb = self._lockstep_paced if self.lockstep.enabled else self._tick_paced
        if rtf > 0:
            self._pace = self.node.create_timer(self.tick_ns * 1e-9 / rtf, cb, clock=self._steady)
        elif self.lockstep.enabled and not self._waiting and self._started:
            self._guard.trigger()

    # -- lockstep (rclpy) -------------------------------------------------------------------
    def _ack_callback(self, name):
        def cb(msg):
            h = Handoff.parse(msg.data)
            if h.t_ns > self._acked.get(name, h.t_ns):
                self._acked[name] = h.t_ns
                if h.t_ns > 0 and h.t_ns >= self.t_ns:
                    self._totals = h.totals    # what the graph published up to this tick
            if self._waiting and all(v >= self.t_ns for v in self._acked.values()):
                self._tick_done()
        return cb

    def _tick_done(self) -> None:
        """Every participant acknowledged tick t_ns (or the wait timed out): the end, or the next
        tick (at once as fast as possible, else when the pacing timer is due)."""
        self._waiting = False
        if self._end_ns is not None and self.t_ns >= self._end_ns:
            self._finish()
        elif self.real_time_factor <= 0 or self._due:
            self._due = False
            self._guard.trigger()   # the step runs in a later executor pass

    def _unmatched(self) -> List[str]:
        """What holds the start, in words: participants not ready, own inputs not matched."""
        late = [p for p, v in self._acked.items() if v < 0]
        out = [f"participant{'s' if len(late) > 1 else ''} {', '.join(late)} not ready"] \
            if late else []
        out += [f"no publisher on {t}" for t in _unmatched_inputs(self.node,
                                                                   self.lockstep.optional)]
        return out

    def _lockstep_poll(self) -> None:
        now = _time.monotonic()
        if self.ended:
            return
        if not self._started:
            missing = self._unmatched()
            if not missing:
                self._log.info(f"lockstep: {len(self._acked)} participants ready after "
                               f"{now - self._start_wall:.2f} s; starting")
                self._start()
                return
            # the participants' processes are waited for (they start in a few seconds; a node
            # that failed to start is said every START_LOG_S); own inputs at most start_timeout_s
            ready = all(v >= 0 for v in self._acked.values())
            if ready and self._all_ready_wall is None:
                self._all_ready_wall = now
            if ready and now - self._all_ready_wall >= self.lockstep.start_timeout_s:
                self._log.warning(f"lockstep: starting after {now - self._start_wall:.1f} s "
                                  f"without: " + "; ".join(missing))
                self._start()
            elif not ready and (gone := self._gone_before_ready(now)):
                self._log.error(f"lockstep: participant '{gone}' left the graph before it was "
                                f"ready (waited {now - self._start_wall:.1f} s for its ready "
                                f"message on {ACK_PREFIX}{gone}); ending without a tick")
                self._give_up("lockstep participant gone")
            elif not ready and now - self._start_wall >= PARTICIPANT_START_TIMEOUT_S:
                self._log.error(f"lockstep: {'; '.join(missing)} after "
                                f"{now - self._start_wall:.0f} s (did its process fail to "
                                f"start?); ending without a tick")
                self._give_up("lockstep participants missing")
            elif now - self._start_logged >= START_LOG_S:
                self._start_logged = now
                # the same clock and format as the start's line (waited since the start-up)
                if ready:
                    at = self._all_ready_wall - self._start_wall + self.lockstep.start_timeout_s
                    limit = f"starting without them after {at:.1f} s"
                else:
                    limit = f"giving up after {PARTICIPANT_START_TIMEOUT_S:.1f} s"
                self._log.info("lockstep: waiting for: " + "; ".join(missing)
                               + f" ({now - self._start_wall:.1f} s so far; {limit})")
            return
        if now - self._gone_checked >= LEFT_CHECK_S:
            self._gone_checked = now
            self._say_left()
        if not self._waiting:
            if self._inputs_since is not None and \
                    now - self._inputs_since > self.lockstep.timeout_s:
                self._inputs_timeout()
            return
        if now - self._t_wait0 > DEPARTED_CHECK_S and self._last_departed():
            if all(v >= self.t_ns for v in self._acked.values()):
                self._tick_done()
        elif now - self._t_wait0 > self.lockstep.timeout_s:
            late = [p for p, v in self._acked.items() if v < self.t_ns]
            self.timeouts += 1
            self._log.warning(f"lockstep: tick t = {self.t_ns * 1e-9:.3f} s: no acknowledgement "
                              f"from {', '.join(late)} within {self.lockstep.timeout_s:g} s; "
                              f"going on ({self.timeouts} timeouts so far)",
                              throttle_duration_sec=1.0)
            self._tick_done()

    def _say_left(self) -> None:
        """A participant whose node has left the graph during the run (ended by a signal, a
        crash): one warning naming it and the sim time, once; the chain passes over it (the
        participant after it, or this clock source for the last one)."""
        from .stop import STOP
        if STOP.reason is not None:     # the whole graph is stopping: they leave with it
            return
        names = set(self.node.get_node_names())
        for p in self.lockstep.peers:
            if p not in names and p not in self._left:
                self._left.add(p)
                self._log.warning(f"lockstep: participant '{p}' has left the graph at t = "
                                  f"{self.t_ns * 1e-9:.2f} s (tick {self.ticks}); the run goes on "
                                  "without it: its topics end there")

    def _gone_before_ready(self, now: float) -> Optional[str]:
        """A participant not ready yet whose node was in the graph and is no longer (its process
        ended, e.g. a parameter error at start-up): its name, else None. The graph's node names
        are looked at every GONE_CHECK_S."""
        if now - self._gone_checked < GONE_CHECK_S:
            return None
        self._gone_checked = now
        names = set(self.node.get_node_names())
        for p, v in self._acked.items():
            if v >= 0:
                continue
            if p in names:
                self._seen.add(p)
            elif p in self._seen:
                return p
        return None

    def _give_up(self, reason: str) -> None:
        """The start failed: no tick, this process ends with status 1 (the launch ends with it)."""
        self.ended = True
        from .stop import request_stop
        request_stop(reason, status=1)

    def _start(self) -> None:
        """Every participant is ready: from now on only the last one's acknowledgement is
        waited for (each participant waits for the one before it: one message per participant
        per tick, the chain ends here)."""
        last = self._chain[-1]
        for p, sub in self._ack_subs.items():
            if p != last:
                self.node.destroy_subscription(sub)
        self._ack_subs = {last: self._ack_subs[last]}
        self._acked = {last: self._acked[last]}
        # from now on what the node publishes is counted, what it receives counted and held
        # until its step (every node is built: their publishers and subscriptions exist)
        self._start_ns = _time.time_ns()
        self._traffic = Traffic(self.node)
        self._inbox = Inbox(self.node, self._start_ns, on_arrival=self._on_input)
        self._started = True
        self._advance()

    def _last_departed(self) -> bool:
        """The chain's last participant has left the graph: wait for the one before it (its last
        acknowledgement comes at once, transient local), or for none. True if it moved."""
        last = self._chain[-1] if self._chain else None
        if last is None or not _departed(self._log, last, self._ack_subs[last],
                                         say=last not in self._left):
            return False
        self._left.add(last)
        self.node.destroy_subscription(self._ack_subs.pop(last))
        del self._acked[last]
        self._chain.pop()
        if self._chain:
            p = self._chain[-1]
            self._acked[p] = -1
            self._ack_subs[p] = self.node.create_subscription(String, ACK_PREFIX + p,
                                                              self._ack_callback(p), ack_qos())
        return True

    def _lockstep_paced(self) -> None:
        if not self._started or self.ended:
            return
        if self._waiting:
            self._due = True
        else:
            self._advance()

    def _on_input(self) -> None:
        """A message reached the node (the executor ran its subscription): a step waiting for
        its announced inputs is re-checked (in a later executor pass)."""
        if self._inputs_since is not None:
            self._guard.trigger()

    def _inputs_timeout(self) -> None:
        """The announced inputs did not all come within lockstep_timeout_s: say which, take them
        as lost, step."""
        self._inbox.take()
        self._inbox.give_up(self._totals, self._log, self.lockstep.timeout_s,
                            f"step to t = {(self.t_ns + self.tick_ns) * 1e-9:.3f} s")
        self._inputs_since = None
        self._advance()

    def _advance(self) -> None:
        """The next step, once every message the last hand-off announced has reached the node
        (else: wait for them, :meth:`_on_input`): those delivered in publish order, then the
        step (outputs, /clock, the tick's hand-off)."""
        if not self._started or self._waiting or self.ended:
            return
        inbox = self._inbox
        inbox.take()
        if inbox.missing(self._totals):
            if self._inputs_since is None:
                self._inputs_since = _time.monotonic()
                self.late_ticks += 1
            return
        self._inputs_since = None
        self._traffic.begin()
        inbox.deliver()
        self._tick()
        self._waiting = True
        self._t_wait0 = _time.monotonic()


class LockstepGate:
    """The participant side of lockstep, run by the rclpy backend around a node (not node code).

    The participants form a chain in graph order: the first takes each tick from the clock
    source's tick message (``/twin_lockstep/tick``), every other one from the acknowledgement of
    the participant before it (``/twin_lockstep/<node>``: that one has the tick done, and so, by
    induction, have all before it), and the clock source waits for the last one's: one message
    per participant per tick, each a :class:`~twin_runtime.lockstep_traffic.Handoff` with the
    graph's message counts. The node's own ``/clock`` subscription (rclpy's TimeSource) is
    removed; its subscriptions deliver into an :class:`~twin_runtime.lockstep_traffic.Inbox`
    and its publishers count (:class:`~twin_runtime.lockstep_traffic.Traffic`);
    :func:`spin_lockstep` waits until the inbox has what the hand-off announces, applies the tick
    to the node's clock, runs the node's callbacks and then :meth:`acknowledge`. Before the first
    tick it announces readiness (a hand-off of t = 0) every 0.1 s once its inputs have matched
    publishers (or after ``start_timeout_s``, with a warning naming what did not match) and the
    participant before it is ready. A participant before it that leaves the graph (its process
    killed) is passed over once DDS notices it gone.
    """

    def __init__(self, node, cfg: LockstepConfig):
        from rclpy.clock import Clock as RosClock, ClockType
        from rclpy.node import Node
        self.node = node
        self.cfg = cfg
        self._log = node.get_logger()
        self._time_source = _take_time_source(node)
        self.inbox = Inbox(node)
        self.traffic = Traffic(node)
        # the handshake on a hidden node of its own, so that waiting for a tick runs only the
        # handshake's callbacks
        self.gate_node = Node(f"_lockstep_{node.get_name()}", context=node.context,
                              use_global_arguments=False, start_parameter_services=False,
                              enable_rosout=False)
        g = self.gate_node
        self._pending: Optional[Handoff] = None
        self._done_ns = 0
        #: ticks acted on, and those of them whose announced inputs were not all there with the
        #: hand-off (DDS delivered them after it: waited for)
        self.ticks = self.late_ticks = 0
        self._last_ack = Handoff(0)
        self._late = None
        # the chain: the first participant takes the tick from the clock source, each other one
        # from the acknowledgement of the participant before it (which has the tick done)
        self._chain = list(cfg.peers)
        self._prev_ready = not self._chain
        self._since = _time.monotonic()
        self._tick_sub = self._subscribe_prev()
        self._ack = g.create_publisher(String, ACK_PREFIX + node.get_name(), ack_qos())
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._t0 = _time.monotonic()
        self._ready = self._warned = False
        self._ready_timer = g.create_timer(0.1, self._announce, clock=self._steady)

    def _subscribe_prev(self):
        topic = ACK_PREFIX + self._chain[-1] if self._chain else TICK_TOPIC
        return self.gate_node.create_subscription(String, topic, self._on_tick, ack_qos())

    def late_subscriptions(self) -> list:
        """The node's subscriptions that participants after it (or nodes outside the lockstep)
        publish on: what is waiting there when a tick comes was published during the tick
        before, and is run at that tick's time, as the local backend delivers it. The rest (the
        clock source's outputs, the earlier participants') belongs to the new tick. From the ROS
        graph's publishers, once, at the first tick (every participant is up by then)."""
        if self._late is None:
            early = set(self.cfg.peers) | {self.node.get_name()} | {
                i.node_name for i in self.gate_node.get_publishers_info_by_topic(CLOCK_TOPIC)}
            self._late = [s for s in self.inbox.subs
                          if {i.node_name for i in
                              self.node.get_publishers_info_by_topic(s.topic_name)} - early]
        return self._late

    def destroy(self) -> None:
        if self.late_ticks:
            self._log.info(f"lockstep: {self.late_ticks} of {self.ticks} ticks waited for inputs "
                           "DDS delivered after their hand-off")
        self.gate_node.destroy_node()

    def _on_tick(self, msg) -> None:
        """The clock source's tick (first participant) or the previous participant's
        acknowledgement."""
        h = Handoff.parse(msg.data)
        if h.t_ns == 0:                 # the previous participant is ready
            self._prev_ready = True
            return
        if h.t_ns <= self._done_ns:     # a tick we did already (the chain moved past one that
            self._ack.publish(String(data=self._last_ack.text()))     # left): acknowledge again
            return
        self._pending = h
        self.inbox.set_start(h.start_ns)
        if self._ready_timer is not None:
            self._ready_timer.cancel()
            self.gate_node.destroy_timer(self._ready_timer)
            self._ready_timer = None

    def _announce(self) -> None:
        if not self._ready:
            missing = _unmatched_inputs(self.node, self.cfg.optional)
            waited = _time.monotonic() - self._t0
            if missing and waited < self.cfg.start_timeout_s:
                return
            if missing and not self._warned:
                self._warned = True
                self._log.warning(f"lockstep: ready after {waited:.1f} s without a publisher on "
                                  + ", ".join(missing))
            if not self._prev_ready:
                return          # the chain: after the participant before it, however long
            self._ready = True
        self._ack.publish(String(data=Handoff(0).text()))

    def ready_tick(self) -> Optional[Handoff]:
        """The pending tick (the previous participant has it done), else None. After the first
        tick, a previous participant that left the graph is passed over."""
        end_ns = self.cfg.duration_s * 1e9
        if self._pending is None and self._chain and self._done_ns > 0 and \
                not (end_ns > 0 and self._done_ns >= end_ns - 1) and \
                _time.monotonic() - self._since > DEPARTED_CHECK_S and \
                _departed(self._log, self._chain[-1], self._tick_sub):
            self.gate_node.destroy_subscription(self._tick_sub)
            self._chain.pop()
            self._tick_sub = self._subscribe_prev()
            self._since = _time.monotonic()
        return self._pending

    def await_inputs(self, executor, h: Handoff, is_ok: Callable[[], bool]) -> None:
        """Until the node's subscriptions have every message hand-off ``h`` announces: what is
        waiting taken at once (no wait set), the rest waited for on the executor (the node's and
        the gate's callbacks: a subscription's hands its message to the inbox), at most
        ``lockstep_timeout_s``; then one error naming each topic and the count waited for, and
        the missing messages taken as lost."""
        inbox = self.inbox
        inbox.take()
        self.ticks += 1
        if not inbox.missing(h.totals):
            return
        self.late_ticks += 1
        nodes = [self.gate_node, self.node]
        deadline = _time.monotonic() + self.cfg.timeout_s
        while is_ok():
            left = deadline - _time.monotonic()
            if left <= 0:
                break
            _run_one(executor, nodes, left)
            inbox.take()                # what came with it, at once
            if not inbox.missing(h.totals):
                return
        inbox.give_up(h.totals, self._log, self.cfg.timeout_s, f"tick t = {h.t_ns * 1e-9:.3f} s")

    def apply(self, h: Handoff) -> None:
        """Set the node's ROS time to the tick (what TimeSource.clock_callback does)."""
        _set_time(self._time_source, h.t_ns)

    def acknowledge(self, h: Handoff) -> None:
        """The tick is done: the hand-off to the next participant (or the clock source), with
        the counts it got plus what the node published."""
        self._done_ns = h.t_ns
        self._pending = None
        self._since = _time.monotonic()
        self._last_ack = Handoff(h.t_ns, h.start_ns, self.traffic.end(h.totals))
        self._ack.publish(String(data=self._last_ack.text()))


#: a participant without a tick for this long runs its node's executor callbacks (parameter
#: services; the messages that arrived go to the inbox, held for the next tick) [s]
IDLE_SERVE_S = 0.2


def spin_lockstep(executor, gate: LockstepGate, is_ok: Callable[[], bool],
                  on_tick: Optional[Callable[[int], None]] = None) -> None:
    """The participant's executor loop. While it waits for a tick, only the handshake runs (the
    gate's own node: the hand-offs); what reaches the node waits (in its subscriptions, or in
    the inbox). A tick the gate lets through: every message its hand-off announces awaited
    (:meth:`LockstepGate.await_inputs`); what the later participants published during the tick
    before, at that tick's time; the node's clock set to the tick; what else is waiting (the
    clock source's outputs, the earlier participants'), in publish order, then the node's timers
    and what they cause; ``on_tick(t_ns)`` (the node's ``lockstep_tick``: the recorder writes
    the tick's messages); the acknowledgement. The order of the local backend, exactly."""
    executor.add_node(gate.gate_node)
    gate_nodes, nodes = [gate.gate_node], [gate.node]
    inbox, traffic = gate.inbox, gate.traffic
    idle = served = _time.monotonic()
    try:
        while is_ok():
            _run_one(executor, gate_nodes, 0.05)
            h = gate.ready_tick()
            if h is not None:
                gate.await_inputs(executor, h, is_ok)
                traffic.begin()
                inbox.deliver(gate.late_subscriptions())
                gate.apply(h)
                _fast_drain(nodes, inbox)
                if on_tick is not None:
                    on_tick(h.t_ns)
                gate.acknowledge(h)
                idle = _time.monotonic()
                if idle - served > SERVE_S:     # parameter services between two ticks
                    served = idle
                    _serve(executor, nodes, inbox)
            elif _time.monotonic() - idle > IDLE_SERVE_S:
                _serve(executor, nodes, inbox)
                idle = served = _time.monotonic()
    finally:
        executor.remove_node(gate.gate_node)
        gate.destroy()


def _run_one(executor, nodes, timeout_sec: float) -> bool:
    """The executor's next callback of ``nodes`` ready within ``timeout_sec``, run (what it
    raised, raised); False when none was ready."""
    from rclpy.executors import TimeoutException
    try:
        handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=timeout_sec, nodes=nodes)
    except TimeoutException:
        return False
    handler()
    if handler.exception() is not None:
        raise handler.exception()
    return True


def _serve(executor, nodes, inbox: Inbox) -> None:
    """Every executor callback of ``nodes`` ready now (parameter services, guard conditions),
    until none is; the messages waiting go to the inbox first (taken directly, for the next
    tick), so that the executor's wait set has only the rest to run."""
    inbox.take()
    while _run_one(executor, nodes, 0.0):
        pass


def _take_in_order(nodes) -> List[tuple]:
    """Every message waiting in the subscriptions of ``nodes``, taken now, as (callback, args) in
    the order they were published (their source time stamps): the order the local backend
    delivers them in (one FIFO), where rclpy's executor would run them subscription by
    subscription (a phase change and a set-point of one tick would swap)."""
    return _take_in_order_subs([sub for node in nodes for sub in node.subscriptions])


def _take_in_order_subs(subs) -> List[tuple]:
    """:func:`_take_in_order` of these subscriptions."""
    from rclpy.subscription import Subscription
    with_info = Subscription.CallbackType.WithMessageInfo
    taken = []
    for sub in subs:
        args_of = (lambda m, i: (m, i)) if sub._callback_type is with_info else \
            (lambda m, i: (m,))
        take_waiting(sub, lambda m, i, sub=sub, args_of=args_of: taken.append(
            (i["source_timestamp"], len(taken), sub.callback, args_of(m, i))))
    taken.sort(key=lambda r: (r[0], r[1]))
    return [(cb, args) for _, _, cb, args in taken]


def _run_ready(nodes, inbox: Optional[Inbox] = None) -> bool:
    """One pass without a wait set: the waiting messages of ``nodes`` in publish order
    (:func:`_take_in_order`; with an ``inbox``, what it holds: taken before, and after the
    timers), then their timers that are due (as the executor takes them). True if anything
    ran."""
    if inbox is not None:
        ran = inbox.deliver()
    else:
        batch = _take_in_order(nodes)
        for callback, args in batch:
            callback(*args)
        ran = bool(batch)
    for node in nodes:
        for tmr in node.timers:
            try:
                with tmr.handle:
                    if not tmr.handle.is_timer_ready():
                        continue
                    tmr.handle.call_timer()
            except Exception as exc:  # noqa: BLE001 - a destroyed timer: skip it
                if type(exc).__name__ != "InvalidHandle":
                    raise
                continue
            tmr.callback()
            ran = True
    if ran and inbox is not None:
        inbox.take()            # what the node sent itself
    return ran


def _fast_drain(nodes, inbox: Optional[Inbox] = None) -> None:
    """Messages and due timers of ``nodes`` until none is left (no wait set: the tick's hot
    path; services and the rest are :func:`_drain`'s)."""
    while _run_ready(nodes, inbox):
        pass


def _drain(executor, nodes=None) -> None:
    """Run every callback ready now (of ``nodes``, None: all of the executor's), until none is:
    messages in publish order and due timers (:func:`_run_ready`), then the rest (parameter
    services, guard conditions) through the executor, then what those caused."""
    if nodes is None:
        nodes = executor.get_nodes()
    while _run_ready(nodes) | _run_one(executor, nodes, 0.0):     # both, each pass
        pass


#: on the tick's hot path, the executor (parameter services, guard conditions) is run at least
#: this often [s]
SERVE_S = 0.02


class ComposedParticipant:
    """A participant of a composed graph (every node in one process): its /clock subscription
    (rclpy's TimeSource) is replaced by :meth:`apply`, called by :func:`run_composed`."""

    def __init__(self, node, instance, before_clock: bool = False):
        self.node = node
        self.on_tick = getattr(instance, "lockstep_tick", None)
        #: listed before the clock source in the graph file: acts before its step, as its timer
        #: fires first on the local backend (antistall's compressor programme)
        self.before_clock = before_clock
        self._time_source = _take_time_source(node)

    def apply(self, t_ns: int) -> None:
        _set_time(self._time_source, t_ns)


def _act(p: ComposedParticipant, t: int) -> None:
    """A participant's tick: what reached it now is of this tick (the plant's outputs, the
    earlier participants'): at the tick's time, in publish order, then its timers."""
    p.apply(t)
    _fast_drain([p.node])
    if p.on_tick is not None:
        p.on_tick(t)


def run_composed(executor, clock: "ClockSource", participants: List[ComposedParticipant],
                 is_ok: Callable[[], bool]) -> None:
    """Lockstep with every node of the graph in this process and one executor: the order of the
    local backend, scheduled directly instead of through acknowledgement topics. Each tick: the
    callbacks ready (parameter services; what the participants published last tick to the
    plant and to the participants before them, at the old time, as the local backend delivers
    them), the participants listed before the clock source, the clock source's step (outputs,
    then /clock), then each other participant in graph order:
    its clock set to the tick, what reached it (the plant's outputs, the earlier participants')
    in publish order, its timers and what they cause, its ``lockstep_tick``. Messages between
    nodes of one process are delivered at
    publish time (Cyclone DDS), so nothing is waited for. ``real_time_factor`` > 0 paces on the
    steady clock (the executor serves callbacks while it waits); 0 runs as fast as possible."""
    log = clock.node.get_logger()
    log.info(f"lockstep (composed): {len(participants)} participants in this process; starting")
    tick_s = clock.tick_ns * 1e-9
    due = served = _time.monotonic()
    everyone = executor.get_nodes()
    while is_ok() and not clock.ended:
        if _time.monotonic() - served > SERVE_S:
            _drain(executor)
            served = _time.monotonic()
        else:
            _fast_drain(everyone)
        rtf = clock.real_time_factor
        if rtf > 0:
            due += tick_s / rtf
            while is_ok():
                wait = due - _time.monotonic()
                if wait <= 0:
                    break
                executor.spin_once(timeout_sec=min(wait, 0.1))
            if _time.monotonic() - due > 1.0:      # far behind (a pause): do not race to catch up
                due = _time.monotonic()
        else:
            due = _time.monotonic()
        t = clock.t_ns + clock.tick_ns
        for p in participants:
            if p.before_clock:
                _act(p, t)
        _fast_drain([clock.node])        # what they published reaches the step
        clock._tick()
        for p in participants:
            if not p.before_clock:
                _act(p, t)
        if clock._end_ns is not None and t >= clock._end_ns:
            clock._finish()
