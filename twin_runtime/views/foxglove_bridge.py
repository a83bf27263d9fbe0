"""The Foxglove view: a Foxglove WebSocket server (foxglove-sdk) streaming a twin's topics.

Every topic is a channel with its ROS 2 schema: ``schemaEncoding`` ``ros2msg`` with the full
definition rosbag2 writes (twin_runtime.bag.definitions.full_text) and message ``encoding`` ``cdr``
(the bytes of twin_runtime.bag.cdr, the same as in the project's bags), so Foxglove decodes them as
the std_msgs they are. ``/clock`` also drives the server time (the ``time`` capability: Foxglove's
clock follows sim time). Message log times are sim time [ns]. For a twin with a 3D scene (its view
profile's ``scene``), ``<prefix>scene`` carries a ``foxglove.SceneUpdate`` of the line
(twin_runtime.views.scene) each time the vehicle position arrives, at most ``scene_rate_hz`` per wall
second. The server is read-only: no client-publish, parameter or service capability is advertised.

``FoxgloveBridge(host, port, profile, geometry)``: ``add_topic(name, type_name)``, then
``publish(topic, t_ns, msg)`` (a message object: serialised here) or ``publish_cdr(topic, t_ns,
data)`` (CDR bytes, from a bag); ``stop()`` sends what is queued and closes.

Both only queue the message (a deque append on the caller's thread, the runtime's); a sender thread
of the bridge (or, with ``sender_thread=False``, whoever calls ``flush()``: the capped TopicTap's
ticker) serialises and hands the queue to the server every 1/30 s, in order. Each hand-over
to foxglove-sdk wakes its network thread, which costs tens of microseconds of CPU when it comes
alone between two plant steps, and a few when it comes in a burst (benchmarks/views.py).
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Dict, Optional

from ..bag import cdr
from ..bag.definitions import full_text
from .errors import LOCALHOST, ViewError, check_port_free
from .scene import scene_entities, scene_update

__all__ = ["FoxgloveBridge", "DEFAULT_PORT", "scene_topic"]

DEFAULT_PORT = 8765
#: messages queued per client before the oldest is dropped (foxglove-sdk's default is 1024: less
#: than one burst of a bag played as fast as possible)
BACKLOG = 16384
#: [s] the wait at stop() for the SDK's per-client send queues to reach the sockets
DRAIN_S = 0.5
_SCENE_ROLES = ("position", "vp1", "vp2", "va1", "va2")


def scene_topic(profile: dict) -> str:
    """The topic of a profile's 3D scene (``/aeromovel/scene``)."""
    return profile["prefix"] + "scene"


class _Listener:
    """foxglove.websocket.ServerListener: notes the first subscription (nothing else is handled:
    the server advertises no capability through which a client could send anything)."""

    def __init__(self, event: threading.Event):
        self._event = event

    def on_subscribe(self, client, channel) -> None:
        self._event.set()

    def on_unsubscribe(self, client, channel) -> None:
        return None


class FoxgloveBridge:
    """A Foxglove WebSocket server on ``host:port`` (0: any free port; ``.port`` says which)."""

    def __init__(self, *, host: str = LOCALHOST, port: int = DEFAULT_PORT,
                 profile: Optional[dict] = None, geometry: Optional[Dict[str, float]] = None,
                 name: str = "pneumatic_twins", scene_rate_hz: float = 20.0,
                 sender_thread: bool = True):
        try:
            import foxglove
            from foxglove.websocket import Capability
        except ImportError as exc:
            raise ViewError(f"the Foxglove view needs foxglove-sdk ({exc}): pip install "
                            "'pneumatic_twins[views]'") from None
        check_port_free(host, port, "Foxglove server")
        self._foxglove = foxglove
        self.context = foxglove.Context()
        #: set when a client first subscribes to a channel (``bag view`` plays from then on)
        self.subscribed = threading.Event()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port,
                                                context=self.context,
                                                capabilities=[Capability.Time],
                                                message_backlog_size=BACKLOG,
                                                server_listener=_Listener(self.subscribed))
        except RuntimeError as exc:
            raise ViewError(f"--port {port}: the Foxglove server cannot start on {host}:{port}: "
                            f"{str(exc).splitlines()[0]}") from None
        self.port = self.server.port
        self.host = host
        self.channels: Dict[str, tuple] = {}       # topic -> (log, serializer)
        self.geometry = dict(geometry or {})
        self.profile = profile
        self._state: Dict[str, float] = {}
        self._scene_roles: Dict[str, str] = {}
        self.scene_channel = None
        self.scenes = 0
        self._scene_dt = 1.0 / scene_rate_hz
        self._scene_next = 0.0
        self._queue = deque()
        self._stop = threading.Event()
        self._sender = None
        if sender_thread:          # else the caller calls flush() (the tap's ticker does)
            self._sender = threading.Thread(target=self._send_loop, name="foxglove-view-sender",
                                            daemon=True)
            self._sender.start()
        if profile is not None and profile.get("scene"):
            from foxglove.channels import SceneUpdateChannel
            self.scene_channel = SceneUpdateChannel(scene_topic(profile), context=self.context)
            self._scene_roles = {profile["roles"][r]: r for r in _SCENE_ROLES
                                 if r in profile["roles"]}

    def add_topic(self, topic: str, type_name: str) -> None:
        """Advertise ``topic`` with the ros2msg schema of ``type_name`` (once per topic)."""
        if topic in self.channels:
            return
        fg = self._foxglove
        schema = fg.Schema(name=type_name, encoding="ros2msg",
                           data=full_text(type_name).encode("utf-8"))
        ch = fg.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)
        self.channels[topic] = (ch, ch.base.log, cdr.serializer(type_name))

    def publish(self, topic: str, t_ns: int, msg) -> None:
        """Queue message object ``msg`` of ``topic`` (sim time ``t_ns``)."""
        self._queue.append((topic, t_ns, msg, False))

    def publish_cdr(self, topic: str, t_ns: int, data: bytes) -> None:
        """Queue the CDR bytes ``data`` of ``topic`` (sim time ``t_ns``)."""
        self._queue.append((topic, t_ns, data, True))

    def _send_loop(self) -> None:
        while not self._stop.wait(1.0 / 30.0):
            self.flush()
        self.flush()

    def flush(self) -> None:
        """Send every queued message now (the sender thread's job; also at stop)."""
        q = self._queue
        channels = self.channels
        while q:
            topic, t_ns, item, is_cdr = q.popleft()
            _ch, log, ser = channels[topic]
            data = item if is_cdr else ser(item)
            log(data, t_ns)
            if topic == "/clock":
                self.server.broadcast_time(t_ns)
                continue
            role = self._scene_roles.get(topic)
            if role is not None:
                self._state[role] = cdr.float64_scalar(data)
                if role == "position":
                    w = time.perf_counter()
                    if w >= self._scene_next:
                        self._scene_next = w + self._scene_dt
                        self.publish_scene(t_ns)

    def scene(self) -> list:
        """The scene's entities now (plain data, twin_runtime.views.scene)."""
        return scene_entities(self.geometry, self._state)

    def publish_scene(self, t_ns: int) -> None:
        if self.scene_channel is not None:
            self.scene_channel.log(scene_update(self.scene(), t_ns), log_time=t_ns)
            self.scenes += 1

    def stop(self, drain_s: float = DRAIN_S) -> None:
        """Send what is queued, give the SDK ``drain_s`` [s] to write its per-client queues to the
        sockets when a client has subscribed (it sends asynchronously: a ``server.stop()`` right
        after the last ``log`` cut the last ~10 ms of a played bag under load), then close."""
        self._stop.set()
        if self._sender is not None:
            self._sender.join(5.0)
        self.flush()
        if drain_s > 0.0 and self.subscribed.is_set():      # a client is there to receive them
            time.sleep(drain_s)
        self.server.stop()
