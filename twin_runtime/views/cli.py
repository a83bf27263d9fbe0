"""The views' commands: ``pneumatic-twins view``, ``layout plotjuggler``, and the parts of ``run
--live`` and ``bag view`` (twin_runtime.cli calls ``attach_view`` and ``cmd_bag_view``)."""
from __future__ import annotations

import threading
import time

from ..cli_args import SignalHandlers, add_graph_options, fail_line, is_bag_dir, nonneg_float, \
    run_duration, signal_exit
from .errors import LOCALHOST, ViewError, warn_host

__all__ = ["register", "attach_view", "add_server_args", "cmd_bag_view", "cmd_view",
           "cmd_layout_plotjuggler"]


def _port(text: str) -> int:
    import argparse
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: accepted 0..65535 (0: any free port)")
    return v


def add_server_args(p, default_port: int, what: str) -> None:
    """``--port`` and ``--host`` of a view server."""
    p.add_argument("--port", type=_port, default=default_port,
                   help=f"port of the {what} (default {default_port}; 0: any free port)")
    p.add_argument("--host", default=LOCALHOST,
                   help=f"address to bind (default {LOCALHOST}: this machine only; another one is "
                        "reachable from the network and says so in one warning line)")


def attach_view(built, cls, *, host: str, port: int, name: str, max_rate_hz=None,
                rate_factor=1.0):
    """Add view node class ``cls`` (twin_runtime.views.nodes) to the built local graph ``built``,
    subscribed to every topic it publishes, with the geometry of the graph's own parameters. A run
    paced at ``rate_factor`` gets every message; an unpaced one (None) the tap's cap
    (twin_runtime.views.tap.UNPACED_MAX_RATE_HZ), unless ``max_rate_hz`` is given."""
    from .tap import UNPACED_MAX_RATE_HZ
    if max_rate_hz is None:
        max_rate_hz = 0.0 if rate_factor else UNPACED_MAX_RATE_HZ
    from ..bag.runinfo import resolved_params
    from ..launch_support import graph_topics
    from .profile import geometry_from_params, profile_for_topics
    g = built.graph
    prof = profile_for_topics(n for n, t in g.topics.items() if t.n_publishers)
    params = {"topics": graph_topics(built.spec, built), "host": host, "port": port,
              "max_rate_hz": float(max_rate_hz)}
    if prof is not None:
        params["twin"] = prof["twin"]
        for k, v in geometry_from_params(prof, resolved_params(built)).items():
            params[f"{prof['params_prefix']}.{k}"] = v
    handle = g.create_node(name, parameters=params)
    return cls(handle)


class _Signals(SignalHandlers):
    """``with _Signals(on_stop) as sig:`` SIGINT / SIGTERM set ``sig.event`` (and call
    ``on_stop``) instead of raising; ``sig.status()`` is then 130 / 143; ``sig.wait()`` blocks
    until one comes. Installed before a server says its address, so no signal finds it missing."""

    def __init__(self, on_stop=None):
        self.event = threading.Event()
        self.signum = None
        self._on_stop = on_stop

    def on_signal(self, signum):
        if self.signum is None:
            self.signum = signum
        self.event.set()
        if self._on_stop is not None:
            self._on_stop()

    def status(self) -> int:
        return signal_exit(self.signum)

    def wait(self) -> int:
        while not self.event.wait(0.5):
            pass
        return self.status()


# --------------------------------------------------------------------------- bag view (Foxglove)

def cmd_bag_view(args) -> int:
    """``bag view BAG``: the bag's topics (and the 3D scene) on a Foxglove server, paced."""
    from ..bag.runinfo import bag_params
    from .bag_source import play, topics_of
    from .foxglove_bridge import FoxgloveBridge
    from .profile import geometry_from_params, profile_for_topics
    if not is_bag_dir(args.bag):
        return fail_line(f"{args.bag}: not a rosbag2 directory (no metadata.yaml or .mcap)")
    try:
        topics = topics_of(args.bag)
        prof = profile_for_topics(t for t, _ in topics)
        geometry = geometry_from_params(prof, bag_params(args.bag)[0]) if prof else {}
        warn_host(args.host)
        bridge = FoxgloveBridge(host=args.host, port=args.port, profile=prof, geometry=geometry)
    except (ViewError, ValueError, OSError) as exc:
        return fail_line(f"{exc}")
    for t, ty in topics:
        bridge.add_topic(t, ty)
    with _Signals() as sig:
        try:
            print(f"Foxglove server: ws://{args.host}:{bridge.port} (open it in Foxglove: Open "
                  "connection > Foxglove WebSocket); Ctrl-C stops", flush=True)
            print("waiting for a client to subscribe ...", flush=True)
            while not bridge.subscribed.wait(0.2):
                if sig.event.is_set():
                    return sig.status()
            time.sleep(0.5)                      # the client's other subscriptions
            n = play(args.bag, bridge.publish_cdr, args.rate_factor or None, sig.event.is_set)
            print(f"played {n} messages", flush=True)
            if not args.exit_at_end and not sig.event.is_set():
                sig.wait()
        finally:
            bridge.stop()
        return sig.status() if sig.event.is_set() else 0


def add_bag_view(bsub) -> None:
    """The ``bag view`` parser (twin_runtime.cli adds it to ``bag``)."""
    from .foxglove_bridge import DEFAULT_PORT
    v = bsub.add_parser("view", help="serve a bag to Foxglove (WebSocket), with the 3D scene",
                        description="Play a rosbag2 bag on a Foxglove WebSocket server: every "
                                    "topic with its ros2msg schema and CDR messages, and the "
                                    "twin's 3D scene; read-only, 127.0.0.1 unless --host.")
    v.add_argument("bag", metavar="BAG", help="rosbag2 directory")
    add_server_args(v, DEFAULT_PORT, "Foxglove server")
    v.add_argument("--rate-factor", metavar="X", type=nonneg_float, default=1.0,
                   help="sim seconds played per wall second (default 1; 0: as fast as possible)")
    v.add_argument("--exit-at-end", action="store_true",
                   help="stop the server when the bag has played (default: serve until Ctrl-C)")
    v.set_defaults(func=cmd_bag_view)


# --------------------------------------------------------------------------- view (synoptic)

def cmd_view(args) -> int:
    from .synoptic_server import SynopticServer
    try:
        if is_bag_dir(args.target):
            warn_host(args.host)           # live, the synoptic node says it
            from .synoptic_data import BagData
            data = BagData(args.target)
            with _Signals() as sig:
                server = SynopticServer(data, host=args.host, port=args.port).start()
                print(f"synoptic page (replay of {args.target}): {server.url}  (Ctrl-C stops)",
                      flush=True)
                try:
                    return sig.wait()
                finally:
                    server.stop()
        return _view_live(args)
    except ViewError as exc:
        return fail_line(exc)


def _view_live(args) -> int:
    from ..graph import build_local, load_graph
    from .nodes import SynopticNode
    spec = load_graph(args.target)
    duration = run_duration(spec, args.duration)
    built = build_local(spec, params_files=args.params, sets=args.sets, log_level="WARN")
    g = built.graph
    with _Signals(g.request_stop) as sig:
        view = attach_view(built, SynopticNode, host=args.host, port=args.port, name="synoptic",
                           rate_factor=args.rate_factor or None)
        try:
            print(f"synoptic page (live {spec.name}): {view.server.url}  (Ctrl-C stops)",
                  flush=True)
            g.run(int(round(duration * 1e9)), rate_factor=args.rate_factor or None)
            if sig.event.is_set():
                return sig.status()
            print(f"run done at t = {g.now_ns / 1e9:.3f} s", flush=True)
            return 0 if args.exit_at_end else sig.wait()
        finally:
            view.close()


# --------------------------------------------------------------------------- layout

def cmd_layout_plotjuggler(args) -> int:
    from .plotjuggler import write_layout
    if not is_bag_dir(args.bag):
        return fail_line(f"{args.bag}: not a rosbag2 directory (no metadata.yaml or .mcap)")
    try:
        path = write_layout(args.bag, args.output)
    except (ViewError, ValueError, OSError) as exc:
        return fail_line(exc)
    print(f"{path}  (open it: plotjuggler -n -l {path}; PlotJuggler offers to load the bag's "
          "MCAP it names)")
    return 0


def register(sub) -> None:
    from .synoptic_server import DEFAULT_PORT
    v = sub.add_parser("view", help="the synoptic web page of a running twin or of a bag",
                       description="Serve the synoptic page of a twin on 127.0.0.1 (unless "
                                   "--host): GRAPH runs the graph on the embedded runtime, paced "
                                   "(live); BAG replays a recording (time slider, play/pause, "
                                   "speed). Open the printed address in a browser.")
    v.add_argument("target", metavar="GRAPH|BAG",
                   help="twin name or graph file (live), or a rosbag2 directory (replay)")
    add_server_args(v, DEFAULT_PORT, "page")
    v.add_argument("--rate-factor", metavar="X", type=nonneg_float, default=1.0,
                   help="live: sim seconds per wall second (default 1; 0: as fast as possible)")
    add_graph_options(v, params="live: extra ROS 2 params YAML (repeatable)",
                      sets="live: override one parameter",
                      duration="live: simulated seconds to run (default: the graph's duration_s)")
    v.add_argument("--exit-at-end", action="store_true",
                   help="live: stop the server when the run ends (default: serve until Ctrl-C)")
    v.set_defaults(func=cmd_view)

    lp = sub.add_parser("layout", help="write viewer layouts for a bag",
                        description="Write a layout file that opens a bag with the twin's plots.")
    lsub = lp.add_subparsers(dest="layout_command", metavar="VIEWER")
    lsub.required = True
    pj = lsub.add_parser("plotjuggler", help="BAG/layout.xml for PlotJuggler",
                         description="Write BAG/layout.xml: PlotJuggler opens the bag with the "
                                     "plots of figs. 9-11 (Aeromovel) or the actuator and valve "
                                     "signals (anti-stall), with only topics the bag has "
                                     "(plotjuggler -n -l BAG/layout.xml).")
    pj.add_argument("bag", metavar="BAG", help="rosbag2 directory")
    pj.add_argument("-o", "--output", metavar="FILE",
                    help="where to write (default BAG/layout.xml)")
    pj.set_defaults(func=cmd_layout_plotjuggler)
