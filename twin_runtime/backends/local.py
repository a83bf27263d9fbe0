"""The local backend: every node of a graph in one process, a deterministic discrete-event executor.

Time is simulated, in integer nanoseconds, starting at 0. The executor

* fires timers in time order; timers due at the same instant fire in creation order (fixed
  tie-break, also after they are rescheduled);
* queues every published message in one FIFO and, after each timer callback, drains it: each message
  goes to every subscriber of its topic, in publish order, before the next timer callback (messages
  published from subscriber callbacks join the same queue and are delivered in the same drain);
* delivers messages published while the nodes are constructed at the start of the run, once every
  node of the graph exists;
* runs as fast as possible, or paced at ``rate_factor`` simulated seconds per wall second;
* stops with :class:`CallbackError` (naming node and topic or timer) when a callback raises.

Every node sees ``use_sim_time = True`` and ``get_clock().now()`` is the simulated time.

The node handle :class:`LocalNode` has the methods of ``rclpy.node.Node`` that docs/architecture.md
lists (and a few more with the same names and signatures). Python API::

    g = LocalGraph()
    node = g.create_node("talker", parameters={"rate_hz": (10.0, "talker.yaml")})
    MyNode(node)                      # a node class wires itself in its constructor
    g.add_listener(lambda topic, msg, t_ns: ..., topics=None)   # sees every message
    g.remove_node_at("talker", 5.0)   # at sim time 5 s: its timers, subscriptions, publishers stop
    g.run(until_ns=10 * 10**9)
"""
from __future__ import annotations

import heapq
import math
import re
import sys
import time as _time
from collections import deque
from typing import Any, Callable, Dict, Iterable, List, NamedTuple, Optional, Tuple

from .. import msg as _msg
from ..params import (ParameterError, GraphError, SetParametersResult, coerce_value,
                      check_parameter_name, check_unknown_keys, type_word, IMPLICIT_PARAMETERS,
                      API_SOURCE)

__all__ = ["LocalGraph", "LocalNode", "LocalTimer", "LocalPublisher", "LocalSubscription",
           "Parameter", "Time", "Duration", "CallbackError", "LogRecord"]

S_TO_NS = 1000 * 1000 * 1000


# --------------------------------------------------------------------------- time

class _Nanoseconds:
    """Equality and order by ``.nanoseconds`` between objects of the same class (rclpy semantics)."""

    __slots__ = ("nanoseconds",)

    def __eq__(self, other):
        return type(other) is type(self) and other.nanoseconds == self.nanoseconds

    def __lt__(self, other):
        return self.nanoseconds < other.nanoseconds

    def __le__(self, other):
        return self.nanoseconds <= other.nanoseconds

    def __gt__(self, other):
        return self.nanoseconds > other.nanoseconds

    def __ge__(self, other):
        return self.nanoseconds >= other.nanoseconds

    __hash__ = None


class Duration(_Nanoseconds):
    """rclpy.duration.Duration look-alike: ``.nanoseconds`` (int)."""

    __slots__ = ()

    def __init__(self, *, seconds=0, nanoseconds=0):
        self.nanoseconds = int(seconds * S_TO_NS) + int(nanoseconds)

    def __repr__(self):
        return f"Duration(nanoseconds={self.nanoseconds})"


class Time(_Nanoseconds):
    """rclpy.time.Time look-alike: ``.nanoseconds`` (int), ``seconds_nanoseconds()``, ``to_msg()``."""

    __slots__ = ()

    def __init__(self, *, seconds=0, nanoseconds=0, clock_type=None):
        self.nanoseconds = int(seconds * S_TO_NS) + int(nanoseconds)

    def seconds_nanoseconds(self) -> Tuple[int, int]:
        return divmod(self.nanoseconds, S_TO_NS)

    def to_msg(self):
        sec, nsec = divmod(self.nanoseconds, S_TO_NS)
        return _msg.Time(sec=sec, nanosec=nsec)

    def __sub__(self, other):
        if isinstance(other, Time):
            return Duration(nanoseconds=self.nanoseconds - other.nanoseconds)
        if isinstance(other, Duration):
            return Time(nanoseconds=self.nanoseconds - other.nanoseconds)
        return NotImplemented

    def __add__(self, other):
        if isinstance(other, Duration):
            return Time(nanoseconds=self.nanoseconds + other.nanoseconds)
        return NotImplemented

    __radd__ = __add__

    def __repr__(self):
        return f"Time(nanoseconds={self.nanoseconds}, clock_type=ROS_TIME)"


def _time_at(t_ns: int, _new=object.__new__, _cls=Time) -> Time:
    """Time(nanoseconds=t_ns) without __init__'s arithmetic."""
    t = _new(_cls)
    t.nanoseconds = t_ns
    return t


class LocalClock:
    """The node clock: simulated time of the graph (rclpy ``ROSClock`` with use_sim_time)."""

    __slots__ = ("_graph",)

    def __init__(self, graph: "LocalGraph"):
        self._graph = graph

    def now(self) -> Time:
        # called by every sensor/summary callback: one Time per instant, shared (Time is
        # immutable, as rclpy's)
        g = self._graph
        t = g._now_time
        if t.nanoseconds != g.now_ns:
            t = g._now_time = _time_at(g.now_ns)
        return t


# --------------------------------------------------------------------------- errors / logging

class CallbackError(RuntimeError):
    """A node callback raised: the run stops. ``node``, ``topic`` (or None for a timer), ``t_ns``."""

    exit_code = 1

    def __init__(self, node: str, where: str, t_ns: int, exc: BaseException, topic=None):
        self.node = node
        self.topic = topic
        self.where = where
        self.t_ns = t_ns
        self.original = exc
        text = str(exc).split("\n")[0]
        super().__init__(f"node '{node}': exception in {where} at t = {t_ns / S_TO_NS:.9g} s: "
                         f"{type(exc).__name__}: {text}")

    def line(self) -> str:
        return "error: " + str(self)


class NullStream:
    """A ``log_stream`` that prints nothing (``None`` means stderr); not a file: nothing to close."""

    def write(self, text):
        return len(text)

    def flush(self):
        pass


#: the one NullStream the callers share
NULL_STREAM = NullStream()


class LogRecord(NamedTuple):
    """(t_ns, level, node, message): a node's log line at sim time t_ns [ns]."""

    t_ns: int
    level: str
    node: str
    message: str


LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}


class LocalLogger:
    """rclpy RcutilsLogger look-alike: debug/info/warning(warn)/error/fatal, ``once``, throttling."""

    __slots__ = ("_graph", "name", "_once", "_last")

    def __init__(self, graph: "LocalGraph", name: str):
        self._graph = graph
        self.name = name
        self._once = set()
        self._last = {}

    def _log(self, level: str, message, once=False, throttle_duration_sec=None,
             skip_first=False, **_ignored):
        text = str(message)
        if once or skip_first or throttle_duration_sec:
            if once:
                key = (level, text)
            else:  # throttled per call site, as rclpy does
                caller = sys._getframe(2)
                key = (level, caller.f_code.co_filename, caller.f_lineno)
            if once:
                if key in self._once:
                    return False
                self._once.add(key)
            if throttle_duration_sec:
                now = self._graph.now_ns
                last = self._last.get(key)
                if last is not None and now - last < throttle_duration_sec * S_TO_NS:
                    return False
                self._last[key] = now
        self._graph._log(level, self.name, text)
        return True

    def debug(self, message, **kw):
        return self._log("DEBUG", message, **kw)

    def info(self, message, **kw):
        return self._log("INFO", message, **kw)

    def warning(self, message, **kw):
        return self._log("WARN", message, **kw)

    warn = warning

    def error(self, message, **kw):
        return self._log("ERROR", message, **kw)

    def fatal(self, message, **kw):
        return self._log("FATAL", message, **kw)


# --------------------------------------------------------------------------- parameters

class Parameter:
    """rclpy.parameter.Parameter look-alike: ``.name``, ``.value``, ``.type_`` (a type word)."""

    __slots__ = ("name", "value")

    def __init__(self, name: str, type_=None, value=None):
        self.name = name
        self.value = value

    @property
    def type_(self) -> str:
        """rclpy's Parameter.Type name of the value (``NOT_SET`` for None; params.type_word)."""
        return type_word(self.value)

    def __repr__(self):
        return f"Parameter(name={self.name!r}, value={self.value!r})"


# --------------------------------------------------------------------------- topics, pubs, subs

_TOPIC_RE = re.compile(r"^(~/?|/)?[A-Za-z_{][A-Za-z0-9_{}/]*$|^/$")


class _Topic:
    """One topic of the graph: its type, its callbacks (taps first, then subscribers), a counter."""

    __slots__ = ("name", "msg_type", "callbacks", "owners", "count", "n_publishers",
                 "n_subscribers", "type_owner", "announced")

    def __init__(self, name: str, msg_type, owner: str):
        self.name = name
        self.msg_type = msg_type
        self.callbacks: List[Callable] = []
        self.owners: List[str] = []
        self.count = 0
        self.n_publishers = 0
        self.n_subscribers = 0
        self.type_owner = owner
        self.announced = False


class LocalPublisher:
    """Returned by ``create_publisher``; ``publish(msg)`` queues the message (hot path)."""

    __slots__ = ("_topic", "_append", "_type", "topic_name", "msg_type", "qos_depth", "_node")

    def __init__(self, graph, topic: _Topic, msg_type, qos_depth, node):
        self._topic = topic
        self._append = graph._queue.append
        self._type = msg_type
        self.topic_name = topic.name
        self.msg_type = msg_type
        self.qos_depth = qos_depth
        self._node = node

    @property
    def topic(self) -> str:
        return self._topic.name

    def publish(self, msg) -> None:
        if type(msg) is not self._type and not isinstance(msg, self._type):
            raise TypeError(f"node '{self._node}': publish on '{self._topic.name}': expected "
                            f"{_msg.type_name(self._type)}, got {type(msg).__name__}")
        self._append((self._topic, msg))

    def destroy(self) -> None:
        pass


class LocalSubscription:
    """Returned by ``create_subscription``."""

    __slots__ = ("topic_name", "msg_type", "callback", "qos_depth")

    def __init__(self, topic_name, msg_type, callback, qos_depth):
        self.topic_name = topic_name
        self.msg_type = msg_type
        self.callback = callback
        self.qos_depth = qos_depth

    @property
    def topic(self) -> str:
        return self.topic_name

    def destroy(self) -> None:
        pass


class LocalTimer:
    """Returned by ``create_timer``: ``cancel()``, ``reset()``, ``timer_period_ns``."""

    __slots__ = ("_graph", "callback", "_period", "_seq", "_serial", "_canceled", "node_name")

    def __init__(self, graph, period_ns: int, callback, seq: int, node_name: str):
        self._graph = graph
        self.callback = callback
        self._period = period_ns
        self._seq = seq
        self._canceled = False
        self.node_name = node_name
        self._serial = -1
        graph._schedule(self, graph.now_ns + period_ns)

    @property
    def timer_period_ns(self) -> int:
        return self._period

    @timer_period_ns.setter
    def timer_period_ns(self, value: int) -> None:
        if int(value) <= 0:
            raise ValueError("timer period must be > 0 on the local backend")
        self._period = int(value)
        self.reset()

    def cancel(self) -> None:
        self._canceled = True

    def reset(self) -> None:
        self._canceled = False
        self._graph._schedule(self, self._graph.now_ns + self._period)

    def destroy(self) -> None:
        self._canceled = True


# --------------------------------------------------------------------------- the node handle

class LocalNode:
    """The node handle of the local backend: the ``rclpy.node.Node`` methods node code may use."""

    def __init__(self, graph: "LocalGraph", name: str, *,
                 parameters: Optional[Dict[str, Any]] = None,
                 remaps: Optional[Dict[str, str]] = None, namespace: str = "/"):
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name or ""):
            raise GraphError(f"invalid node name {name!r}: letters, digits and '_' only, "
                             "not starting with a digit")
        self._graph = graph
        self._name = name
        self._namespace = namespace if namespace.startswith("/") else "/" + namespace
        # overrides: {key: (value, source)}; plain values are accepted too (source '(api)')
        self._overrides: Dict[str, Tuple[Any, str]] = {}
        for k, v in (parameters or {}).items():
            self._overrides[k] = v if (isinstance(v, tuple) and len(v) == 2) else (v, API_SOURCE)
        self._remaps: Dict[str, str] = {}
        for src, dst in (remaps or {}).items():
            self._remaps[self._expand(src)] = self._expand(dst)
        self._parameters: Dict[str, Parameter] = {}
        self._clock = LocalClock(graph)
        self._logger = LocalLogger(graph, name)
        self._publishers: List[LocalPublisher] = []
        self._subscriptions: List[LocalSubscription] = []
        self._timers: List[LocalTimer] = []
        self._on_set_callbacks: List[Callable] = []
        self._descriptors: Dict[str, Any] = {}
        # what rclpy's TimeSource does; on the local backend sim time is always on
        self._parameters["use_sim_time"] = Parameter("use_sim_time", value=True)

    # -- identity
    def get_name(self) -> str:
        return self._name

    def get_namespace(self) -> str:
        return self._namespace

    def get_fully_qualified_name(self) -> str:
        return self._namespace.rstrip("/") + "/" + self._name

    def get_clock(self) -> LocalClock:
        return self._clock

    def get_logger(self) -> LocalLogger:
        return self._logger

    @property
    def graph(self) -> "LocalGraph":
        """The LocalGraph this node lives in (local backend only; node code must not use it)."""
        return self._graph

    # -- parameters
    def declare_parameter(self, name: str, value: Any = None, descriptor=None,
                          ignore_override: bool = False) -> Parameter:
        check_parameter_name(name)
        if name in self._parameters:
            raise ParameterError(f"parameter '{name}' declared twice", node=self._name)
        if isinstance(value, tuple):
            value = list(value)
        if not ignore_override and name in self._overrides and name not in IMPLICIT_PARAMETERS:
            raw, source = self._overrides[name]
            try:
                value = coerce_value(value, raw)
            except TypeError as exc:
                raise ParameterError(file=source, node=self._name, key=name, value=raw,
                                     accepted=str(exc), has_value=True) from None
        param = Parameter(name, value=value)
        self._parameters[name] = param
        self._descriptors[name] = descriptor
        return param

    def declare_parameters(self, namespace: str, parameters, ignore_override: bool = False):
        out = []
        for item in parameters:
            if isinstance(item, str):
                item = (item,)
            pname = f"{namespace}.{item[0]}" if namespace else item[0]
            value = item[1] if len(item) > 1 else None
            out.append(self.declare_parameter(pname, value, None, ignore_override))
        return out

    def describe_parameters(self, names: Iterable[str]) -> list:
        return [self.describe_parameter(n) for n in names]

    def describe_parameter(self, name: str):
        """The descriptor given at declaration (a ``twin_runtime.params.Descriptor``) or None."""
        self.get_parameter(name)
        return self._descriptors.get(name)

    def has_parameter(self, name: str) -> bool:
        return name in self._parameters

    def get_parameter(self, name: str) -> Parameter:
        try:
            return self._parameters[name]
        except KeyError:
            raise ParameterError(f"parameter '{name}' read before it was declared",
                                 node=self._name) from None

    def get_parameters(self, names: Iterable[str]) -> List[Parameter]:
        return [self.get_parameter(n) for n in names]

    def get_parameter_or(self, name: str, alternative_value=None) -> Parameter:
        if name in self._parameters:
            return self._parameters[name]
        return alternative_value if alternative_value is not None else Parameter(name)

    def get_parameters_by_prefix(self, prefix: str) -> Dict[str, Parameter]:
        p = prefix + "." if prefix else ""
        return {k[len(p):]: v for k, v in self._parameters.items() if k.startswith(p)}

    def set_parameters(self, parameter_list) -> List[SetParametersResult]:
        """rclpy's checks, in rclpy's order and with its messages: declared, read-only, type
        (static typing: an int for a DOUBLE is refused, as ``ros2 param set`` is), the
        descriptor's range, then the on-set callbacks (twin_runtime.params: the spec)."""
        results = []
        for p in parameter_list:
            if p.name not in self._parameters:
                results.append(SetParametersResult(False, "parameter not declared"))
                continue
            ok = self._apply_descriptor(p)
            if ok.successful:
                for cb in self._on_set_callbacks:
                    ok = cb([Parameter(p.name, value=p.value)])
                    if not ok.successful:
                        break
            if ok.successful:
                value = list(p.value) if isinstance(p.value, tuple) else p.value
                self._parameters[p.name] = Parameter(p.name, value=value)
            results.append(ok)
        return results

    def _apply_descriptor(self, p) -> SetParametersResult:
        d = self._descriptors.get(p.name)
        if d is None:
            return SetParametersResult(True)
        if d.read_only:
            return SetParametersResult(False, f"Trying to set a read-only parameter: {p.name}.")
        got = Parameter(p.name, value=p.value).type_
        if got != d.type:
            return SetParametersResult(False, f"Wrong parameter type, expected 'Type.{d.type}' "
                                              f"got 'Type.{got}'")
        rng = d.integer_range if got == "INTEGER" else (d.floating_point_range
                                                        if got == "DOUBLE" else [])
        if rng:
            lo, hi = rng[0]
            v = p.value
            if got == "INTEGER":
                if v != lo and v != hi and not lo < v < hi:
                    return SetParametersResult(False, f"Parameter {p.name} out of range. "
                                                      f"Min: {lo}, Max: {hi}, value: {v}")
            elif not (math.isclose(v, lo, rel_tol=1e-6) or math.isclose(v, hi, rel_tol=1e-6)) \
                    and not lo < v < hi:
                return SetParametersResult(False, f"Parameter {p.name} out of range "
                                                  f"Min: {lo}, Max: {hi}, value: {v}")
        return SetParametersResult(True)

    def add_on_set_parameters_callback(self, callback):
        self._on_set_callbacks.append(callback)

    def declared_parameter_names(self) -> List[str]:
        """Names declared so far (local backend only)."""
        return list(self._parameters)

    def check_unknown_parameters(self) -> None:
        """Raise ParameterError if an override names a parameter this node never declared."""
        check_unknown_keys(self._name, self._overrides, self._parameters)

    # -- names
    def _expand(self, topic: str) -> str:
        if not isinstance(topic, str) or not _TOPIC_RE.match(topic) or "//" in topic \
                or (len(topic) > 1 and topic.endswith("/")):
            raise GraphError(f"invalid topic name {topic!r}", node=self._name)
        if topic.startswith("~"):
            rest = topic[1:].lstrip("/")
            base = self.get_fully_qualified_name()
            return base + ("/" + rest if rest else "")
        if topic.startswith("/"):
            return topic
        ns = self._namespace.rstrip("/")
        return f"{ns}/{topic}"

    def resolve_topic_name(self, topic: str, *, only_expand: bool = False) -> str:
        name = self._expand(topic)
        return name if only_expand else self._remaps.get(name, name)

    # -- publishers, subscriptions, timers
    def create_publisher(self, msg_type, topic: str, qos_profile=10, **_kw) -> LocalPublisher:
        name = self.resolve_topic_name(topic)
        t = self._graph._topic(name, msg_type, self._name)
        pub = LocalPublisher(self._graph, t, msg_type, _depth(qos_profile), self._name)
        t.n_publishers += 1
        self._publishers.append(pub)
        self._graph._announce(t)
        return pub

    def create_subscription(self, msg_type, topic: str, callback: Callable, qos_profile=10,
                            **_kw) -> LocalSubscription:
        if not callable(callback):
            raise TypeError(f"node '{self._name}': subscription callback is not callable")
        name = self.resolve_topic_name(topic)
        t = self._graph._topic(name, msg_type, self._name)
        t.callbacks.append(callback)
        t.owners.append(self._name)
        t.n_subscribers += 1
        sub = LocalSubscription(name, msg_type, callback, _depth(qos_profile))
        self._subscriptions.append(sub)
        return sub

    def create_timer(self, timer_period_sec: float, callback: Callable, callback_group=None,
                     clock=None, autostart: bool = True) -> LocalTimer:
        period_ns = int(float(timer_period_sec) * S_TO_NS)  # as rclpy.node.Node.create_timer
        if not math.isfinite(float(timer_period_sec)) or period_ns <= 0:
            raise ValueError(f"node '{self._name}': timer period must be > 0 s on the local "
                             f"backend, got {timer_period_sec!r}")
        timer = self._graph._new_timer(period_ns, callback, self._name)
        if not autostart:
            timer.cancel()
        self._timers.append(timer)
        return timer

    def count_publishers(self, topic: str) -> int:
        t = self._graph.topics.get(self.resolve_topic_name(topic))
        return t.n_publishers if t else 0

    def count_subscribers(self, topic: str) -> int:
        t = self._graph.topics.get(self.resolve_topic_name(topic))
        return t.n_subscribers if t else 0

    def get_topic_names_and_types(self, no_demangle: bool = False):
        return sorted((n, [_msg.type_name(t.msg_type)]) for n, t in self._graph.topics.items())

    def destroy_publisher(self, publisher) -> bool:
        return True

    def destroy_subscription(self, subscription) -> bool:
        t = self._graph.topics.get(subscription.topic_name)
        if t is not None and subscription.callback in t.callbacks:
            i = t.callbacks.index(subscription.callback)
            del t.callbacks[i]
            del t.owners[i]
            t.n_subscribers -= 1
        return True

    def destroy_timer(self, timer) -> bool:
        timer.cancel()
        return True

    def destroy_node(self) -> None:
        for timer in self._timers:
            timer.cancel()

    def _remove(self) -> None:
        """Take the node out of the graph (``LocalGraph.remove_node``): its timers stop, its
        subscriptions receive nothing more, its publishers publish nothing more."""
        self.destroy_node()
        for sub in list(self._subscriptions):
            self.destroy_subscription(sub)
        for pub in self._publishers:
            pub._append = _discard
        self.removed = True


def _discard(_item) -> None:
    """The queue of a removed node's publishers."""


class _NodeRemoval:
    """A one-shot executor event: removes a node at a given sim time, before the timers due then."""

    __slots__ = ("_graph", "callback", "_period", "_seq", "_serial", "_canceled", "node_name")

    def __init__(self, graph, name: str):
        self._graph = graph
        self.callback = self._fire
        self.node_name = name
        self._period = 1
        self._seq = -1                  # before every timer due at the same instant
        self._canceled = False
        self._serial = -1

    def _fire(self) -> None:
        self._canceled = True
        self._graph.remove_node(self.node_name)


def _depth(qos_profile) -> int:
    if isinstance(qos_profile, int):
        return qos_profile
    return int(getattr(qos_profile, "depth", 10) or 10)


# --------------------------------------------------------------------------- the executor

class LocalGraph:
    """The nodes of one process and the discrete-event executor that runs them in sim time (ns)."""

    def __init__(self, *, log_stream=None, log_level: str = "INFO", keep_logs: int = 100000):
        self.now_ns = 0
        self._now_time = _time_at(0)         # LocalClock.now()'s Time of the current instant
        self.topics: Dict[str, _Topic] = {}
        self.nodes: Dict[str, LocalNode] = {}
        self._queue: deque = deque()
        self._heap: List[tuple] = []
        self._timer_seq = 0
        self._serial = 0
        self._stop = False
        self._listeners: List[tuple] = []   # (on_message, topics or None, on_topic)
        self.log_stream = sys.stderr if log_stream is None else log_stream
        self.log_level = log_level
        self.logs: List[LogRecord] = []
        self._keep_logs = keep_logs
        self.stopped_early = False
        #: {node name: sim time [ns] it was removed at} (remove_node, remove_node_at)
        self.removed_nodes: Dict[str, int] = {}
        #: {(topic name, message type): _Topic} of the endpoints whose type differs from the topic's
        self._mistyped: Dict[tuple, _Topic] = {}

    # -- construction
    def create_node(self, name: str, *, parameters=None, remaps=None, namespace="/") -> LocalNode:
        if name in self.nodes:
            raise GraphError(f"two nodes named '{name}' in one graph")
        node = LocalNode(self, name, parameters=parameters, remaps=remaps, namespace=namespace)
        self.nodes[name] = node
        return node

    def remove_node(self, name: str) -> None:
        """Remove node ``name`` now: its timers stop, its subscriptions and publishers go quiet
        (its topics stay, with whatever other nodes publish or subscribe on them)."""
        node = self._node_named(name)
        if name in self.removed_nodes:
            return
        node._remove()
        self.removed_nodes[name] = self.now_ns
        self._log("INFO", name, f"node removed at t = {self.now_ns / S_TO_NS:.9g} s")

    def remove_node_at(self, name: str, t_s: float) -> None:
        """Remove node ``name`` at sim time ``t_s`` [s] (>= the current time), before any timer
        due at that instant fires (so a node removed at t publishes nothing at t)."""
        self._node_named(name)
        try:
            t = float(t_s)
        except (TypeError, ValueError):
            raise GraphError(f"remove node '{name}' at {t_s!r}: accepted a time in s") from None
        t_ns = int(round(t * S_TO_NS)) if math.isfinite(t) else -1
        if t_ns < self.now_ns:
            raise GraphError(f"remove node '{name}' at t = {t_s!r} s: accepted a finite time "
                             f">= the current sim time {self.now_ns / S_TO_NS:g} s")
        self._schedule(_NodeRemoval(self, name), t_ns)

    def _node_named(self, name: str) -> LocalNode:
        node = self.nodes.get(name)
        if node is None:
            raise GraphError(f"no node named {name!r} in this graph (nodes: "
                             f"{', '.join(self.nodes) or 'none'})")
        return node

    def _topic(self, name: str, msg_type, owner: str) -> _Topic:
        t = self.topics.get(name)
        if t is None:
            _msg.type_name(msg_type)  # raises TypeError for a non-message class
            t = _Topic(name, msg_type, owner)
            self.topics[name] = t
        elif t.msg_type is not msg_type:
            # as ROS 2: endpoints of another type are not matched with the topic's (a warning,
            # not an abort); they share a detached topic of their own type, never announced to
            # the listeners (the recorder keeps one type per topic)
            key = (name, msg_type)
            t = self._mistyped.get(key)
            if t is None:
                _msg.type_name(msg_type)  # raises TypeError for a non-message class
                t = _Topic(name, msg_type, owner)
                t.announced = True
                self._mistyped[key] = t
            first = self.topics[name]
            self._log("WARN", owner, f"topic '{name}' has type {_msg.type_name(first.msg_type)} "
                                     f"(node '{first.type_owner}'): this node's "
                                     f"{_msg.type_name(msg_type)} endpoint is not connected to it "
                                     "(its messages reach only endpoints of that type)")
        return t

    def _new_timer(self, period_ns: int, callback, node_name: str) -> LocalTimer:
        seq = self._timer_seq
        self._timer_seq += 1
        return LocalTimer(self, period_ns, callback, seq, node_name)

    def _schedule(self, timer: LocalTimer, t_ns: int) -> None:
        self._serial += 1
        timer._serial = self._serial
        heapq.heappush(self._heap, (t_ns, timer._seq, self._serial, timer))

    # -- listeners (recorder, message counters, summary observers)
    def add_listener(self, on_message: Callable[[str, Any, int], None],
                     topics: Optional[Iterable[str]] = None,
                     on_topic: Optional[Callable[[str, Any], None]] = None) -> None:
        """Call ``on_message(topic, msg, t_ns)`` for every message published on ``topics`` (all
        when None), before any subscriber sees it; ``on_topic(topic, msg_type)`` once per topic
        when its first publisher appears (also for topics that exist already)."""
        sel = None if topics is None else frozenset(topics)
        entry = (on_message, sel, on_topic)
        self._listeners.append(entry)
        for t in self.topics.values():
            if t.announced:
                self._attach(t, entry)

    def _announce(self, t: _Topic) -> None:
        if t.announced:
            return
        t.announced = True
        for entry in self._listeners:
            self._attach(t, entry)

    def _attach(self, t: _Topic, entry) -> None:
        on_message, sel, on_topic = entry
        if sel is not None and t.name not in sel:
            return
        if on_topic is not None:
            on_topic(t.name, t.msg_type)
        if on_message is not None:
            name = t.name

            def tap(msg, _fn=on_message, _name=name, _g=self):
                _fn(_name, msg, _g.now_ns)
            # taps go before subscribers (after earlier taps): the recorder sees a message even if a
            # subscriber then raises
            n_taps = sum(1 for o in t.owners if o == "<listener>")
            t.callbacks.insert(n_taps, tap)
            t.owners.insert(n_taps, "<listener>")

    def message_counts(self) -> Dict[str, int]:
        """{topic: number of messages published} for every topic with a publisher, sorted."""
        return {n: t.count for n, t in sorted(self.topics.items()) if t.n_publishers}

    # -- logging
    def _log(self, level: str, node: str, text: str) -> None:
        if len(self.logs) < self._keep_logs:
            self.logs.append(LogRecord(self.now_ns, level, node, text))
        if self.log_stream is not None and LEVELS[level] >= LEVELS.get(self.log_level, 20):
            sec, nsec = divmod(self.now_ns, S_TO_NS)
            print(f"[{level}] [{sec}.{nsec:09d}] [{node}]: {text}", file=self.log_stream)

    # -- running
    def request_stop(self) -> None:
        """Stop after the current event (safe to call from a signal handler)."""
        self._stop = True

    def _drain(self) -> None:
        q = self._queue
        popleft = q.popleft
        topic = cb = None
        try:
            while q:
                topic, msg = popleft()
                topic.count += 1
                for cb in topic.callbacks:
                    cb(msg)
        except BaseException as exc:
            q.clear()
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            owner = "?"
            if topic is not None and cb is not None:
                for c, o in zip(topic.callbacks, topic.owners):
                    if c is cb:
                        owner = o
                        break
            where = (f"the recorder/listener of topic '{topic.name}'" if owner == "<listener>"
                     else f"subscription callback of topic '{topic.name}'")
            raise CallbackError(owner, where, self.now_ns, exc, topic=topic.name) from exc

    def run(self, until_ns: Optional[int] = None, *, rate_factor: Optional[float] = None,
            progress: Optional[Callable[[int], None]] = None, progress_every: int = 64) -> int:
        """Fire timers (and deliver messages) until sim time ``until_ns`` (inclusive), no timer
        is left, or :meth:`request_stop`. Returns the sim time reached (ns)."""
        if rate_factor is not None and not (rate_factor > 0 and math.isfinite(rate_factor)):
            raise ValueError(f"rate factor must be > 0, got {rate_factor!r}")
        self._stop = False
        self.stopped_early = False
        heap = self._heap
        heappop = heapq.heappop
        q = self._queue
        drain = self._drain
        if q:  # messages published while nodes were constructed
            drain()
        paced = rate_factor is not None
        if paced:
            wall0 = _time.perf_counter()
            sim0 = self.now_ns
            ns_per_wall_s = rate_factor * S_TO_NS
            from ..pacing import LOCAL_REMEDY, PaceMonitor
            monitor = PaceMonitor(min((tm._period for _, _, _, tm in heap), default=S_TO_NS),
                                  lambda text: self._log("WARN", "pacing", text),
                                  setting="--rate-factor", remedy=LOCAL_REMEDY)
        n = 0
        timer = None
        try:
            while heap:
                if self._stop:
                    self.stopped_early = True
                    break
                t = heap[0][0]
                if until_ns is not None and t > until_ns:
                    break
                _, _, serial, timer = heappop(heap)
                if timer._serial != serial or timer._canceled:
                    continue
                if paced:
                    self._pace(wall0 + (t - sim0) / ns_per_wall_s)
                    if self._stop:
                        heapq.heappush(heap, (t, timer._seq, serial, timer))
                        self.stopped_early = True
                        break
                self.now_ns = t
                self._schedule(timer, t + timer._period)
                timer.callback()
                if q:
                    drain()
                if paced:
                    monitor.tick(t, rate_factor)
                n += 1
                if progress is not None and n % progress_every == 0:
                    progress(t)
        except CallbackError:
            raise
        except BaseException as exc:
            if isinstance(exc, (KeyboardInterrupt, SystemExit)) or timer is None:
                raise
            q.clear()
            period = timer._period / S_TO_NS
            raise CallbackError(timer.node_name, f"timer callback (period {period:g} s)",
                                self.now_ns, exc) from exc
        if not self.stopped_early and until_ns is not None and until_ns > self.now_ns:
            self.now_ns = until_ns
        if progress is not None:
            progress(self.now_ns)
        return self.now_ns

    def _pace(self, target_wall: float) -> None:
        while not self._stop:
            delay = target_wall - _time.perf_counter()
            if delay <= 0:
                return
            _time.sleep(min(delay, 0.05))

    # -- after a run
    def check_unknown_parameters(self) -> None:
        for node in self.nodes.values():
            node.check_unknown_parameters()
