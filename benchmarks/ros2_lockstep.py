"""Real-time factor and CPU per tick of a twin graph under ``ros2 launch`` in lockstep, as fast as
possible, and the floor of that design: the same topology with empty nodes.

Needs a sourced ROS 2 Jazzy and the built package (README, "In a ROS 2 Jazzy workspace"):

    python benchmarks/ros2_lockstep.py [--graph aeromovel_closed_loop] [--record] [--composed]
                                       [--floor] [--sim-s 60] [--domain 42]

Runs ``ros2 launch pneumatic_twins GRAPH.launch.py real_time_factor:=0.0 duration:=SIM_S``
(lockstep is the default; ``--record`` adds ``record:=DIR``, ``--composed`` ``composed:=true``) and
waits for it to end by itself at the duration. Wall time: from the clock source's "starting" log
line to its "graph duration ... reached" line (the nodes' own time stamps: no start-up, no
shutdown). CPU: user + system time of every node process (``/proc/PID/stat``, sampled every 0.1 s)
over the same span, per tick.

``--floor``: the same launch plan (participants, lockstep order, recorder) with every node replaced
by an empty one (:class:`FloorNode`) that has the node's publishers and subscriptions on the local
backend and publishes, every tick, as many messages on each topic as the node does on average
(measured by a run of the graph on the local backend): the cost of the ROS plumbing alone, the
least any node code could cost. Last line: JSON.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from _machine import machine  # noqa: E402

_STAMP = r"\[(?:INFO|WARN)\] \[(\d+\.\d+)\] \[[^\]]+\]: "


# -------------------------------------------------------------------------- the floor's nodes

class FloorNode:
    """An empty node with a real node's topology: parameter ``floor`` (JSON: ``pubs`` [[topic,
    type, messages per tick]], ``subs`` [[topic, type]], ``clock``: tick_s if it is the clock
    source). Publishes on a sim-time timer of tick_s (the clock source: from its ClockSource step),
    each topic's share of messages per tick (a fixed pattern: k-th tick publishes
    floor(k r) - floor((k-1) r) messages)."""

    def __init__(self, node):
        from twin_runtime.msg import class_for
        from twin_runtime.params import declare_params
        p = declare_params(node, {"floor": "", "tick_s": 0.05, "real_time_factor": 1.0})
        spec = json.loads(p["floor"])
        self.pubs = [(node.create_publisher(class_for(t), name, 10), class_for(t)(), rate, 0.0)
                     for name, t, rate in spec["pubs"]]
        for name, t in spec["subs"]:
            node.create_subscription(class_for(t), name, lambda m: None, 10)
        self.acc = [0.0] * len(self.pubs)
        if spec.get("clock"):
            from twin_runtime.clock import ClockSource
            self.clock = ClockSource(node, p["tick_s"], lambda t_ns: self._publish(),
                                     p["real_time_factor"])
        else:
            node.create_timer(p["tick_s"], self._publish)

    def _publish(self):
        for i, (pub, msg, rate, _) in enumerate(self.pubs):
            self.acc[i] += rate
            while self.acc[i] >= 1.0 - 1e-12:
                pub.publish(msg)
                self.acc[i] -= 1.0


def floor_topology(graph: str, sim_s: float):
    """{node: {"pubs": [[topic, type, per tick]], "subs": [[topic, type]], "clock": bool}} from
    the graph built and run on the local backend for ``sim_s``."""
    from twin_runtime.graph import build_local, load_graph
    from twin_runtime.msg import type_name
    spec = load_graph(graph)
    b = build_local(spec, with_summary=False, log_stream=open(os.devnull, "w"))
    counts = {}
    b.graph.add_listener(lambda topic, msg, t: counts.__setitem__(topic, counts.get(topic, 0) + 1))
    b.run(sim_s)
    ticks = counts.get("/clock", 1)
    out = {}
    for n in spec.nodes:
        node = b.graph.nodes[n.name]
        pubs = [[p.topic_name, type_name(p.msg_type), counts.get(p.topic_name, 0) / ticks
                 / sum(1 for q in b.graph.nodes.values() for r in q._publishers
                       if r.topic_name == p.topic_name)]
                for p in node._publishers if p.topic_name != "/clock"]
        subs = [[s.topic_name, type_name(s.msg_type)] for s in node._subscriptions
                if s.topic_name != "/clock"]
        out[n.name] = {"pubs": pubs, "subs": subs, "clock": n.clock_source}
    return spec, out


def floor_launch_file(graph, sim_s, record, composed, tmp):
    """A launch file: the graph's launch plan, every node a FloorNode (composed_graph with
    ``--nodes name=ros2_lockstep:FloorNode``), the floor's parameters instead of the params
    files; the launch ends with the clock source, as the twin's."""
    from twin_runtime.launch_support import (composed_graph_launch_text, composed_plan,
                                             graph_topics, launch_plan)
    spec, topo = floor_topology(graph, sim_s)
    tick_s = 0.05
    plan = launch_plan(spec, 0.0, True, record, graph_topics(spec) if record else None, None,
                       sim_s)
    for e in plan:
        if e["name"] in topo:
            extra = dict(e["parameters"][-1])
            extra.update({"floor": json.dumps(topo[e["name"]]), "tick_s": tick_s})
            if topo[e["name"]]["clock"]:
                extra["real_time_factor"] = 0.0
            e["parameters"] = [extra]
            e["executable"] = "ros2_lockstep:FloorNode"
    if composed:
        c = composed_plan(plan, True)
        procs = [(c["arguments"], c["parameters"])]
    else:
        procs = [(["--nodes", f"{e['name']}={e['executable']}"],
                  [composed_plan([e], False)["file"]]) for e in plan]
    clock_i = 0 if composed else [e["name"] for e in plan].index(
        next(n.name for n in spec.nodes if n.clock_source))
    path = os.path.join(tmp, "floor.launch.py")
    with open(path, "w") as f:
        f.write(composed_graph_launch_text(procs, clock_i))
    return path


# -------------------------------------------------------------------------- measuring

def _cpu_s(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def run(cmd, log_path, env, timeout_s=3600):
    """Run the launch to its end; CPU samples of its node processes [(time.time(), {pid: s})]."""
    log = open(log_path, "wb")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True, stdin=subprocess.DEVNULL)
    samples = []
    deadline = time.monotonic() + timeout_s
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            text = open(log_path, errors="replace").read()
            pids = [int(p) for p in re.findall(r"process started with pid \[(\d+)\]", text)]
            cpu = {p: c for p in pids if (c := _cpu_s(p)) is not None}
            samples.append((time.time(), cpu))
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
        proc.wait()
    return proc.returncode, open(log_path, errors="replace").read(), samples


def measure(text, samples):
    """(wall s, ticks, CPU s) of the ticking span, from the log's own time stamps."""
    t0 = float(re.search(_STAMP + r"lockstep.*starting", text).group(1))
    m = re.search(_STAMP + r"graph duration \S+ s reached after (\d+) ticks", text)
    t1, ticks = float(m.group(1)), int(m.group(2))
    before = [c for t, c in samples if t <= t0]
    start = before[-1] if before else samples[0][1]
    end = {}
    for _, c in samples:           # the last value seen of each process (they exit at the end)
        end.update(c)
    cpu = sum(end[p] - start.get(p, end[p]) for p in end)
    return t1 - t0, ticks, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", default="aeromovel_closed_loop")
    ap.add_argument("--record", action="store_true", help="add the recorder node (record:=DIR)")
    ap.add_argument("--composed", action="store_true", help="composed:=true (one process)")
    ap.add_argument("--floor", action="store_true", help="the same topology, empty nodes")
    ap.add_argument("--domain", type=int, default=1 + os.getpid() % 101)
    ap.add_argument("--sim-s", type=float, default=60.0)
    a = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(a.domain), PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join([HERE, env.get("PYTHONPATH", "")])
    tmp = tempfile.mkdtemp(prefix="ros2_lockstep_")
    record = os.path.join(tmp, "bag") if a.record else ""
    if a.floor:
        cmd = ["ros2", "launch", floor_launch_file(a.graph, a.sim_s, record, a.composed, tmp)]
    else:
        cmd = ["ros2", "launch", "pneumatic_twins", f"{a.graph}.launch.py",
               "real_time_factor:=0.0", f"duration:={a.sim_s:g}"]
        cmd += [f"record:={record}"] if record else []
        cmd += ["composed:=true"] if a.composed else []
    load = os.getloadavg()[0]
    rc, text, samples = run(cmd, os.path.join(tmp, "launch.log"), env)
    if rc != 0:
        print(text[-3000:])
        raise SystemExit(f"launch exited {rc}")
    wall, ticks, cpu = measure(text, samples)
    sim = ticks * 0.05
    res = {"graph": a.graph, "floor": a.floor, "record": a.record, "composed": a.composed,
           "sim_s": sim, "ticks": ticks, "wall_s": round(wall, 2),
           "real_time_factor": round(sim / wall, 2), "cpu_s": round(cpu, 2),
           "cpu_ms_per_tick": round(1e3 * cpu / ticks, 3),
           "machine": machine(load_average_1min_before=load,
                              load_average_1min_after=os.getloadavg()[0])}
    print(f"{a.graph}{' floor' if a.floor else ''}{' composed' if a.composed else ''}"
          f"{' +recorder' if a.record else ''}: {sim:g} s sim in {wall:.2f} s wall "
          f"(x{sim / wall:.1f}), CPU {cpu:.2f} s ({1e3 * cpu / ticks:.2f} ms per tick)")
    print(json.dumps(res))
    subprocess.run(["ros2", "daemon", "stop"], env=env, capture_output=True)


if __name__ == "__main__":
    main()
