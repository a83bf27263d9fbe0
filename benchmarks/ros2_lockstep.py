"""Real-time factor of the Aeromovel round trip under ``ros2 launch`` in lockstep, as fast as possible.

Needs a sourced ROS 2 Jazzy and the built package (README, "In a ROS 2 Jazzy workspace"):

    python benchmarks/ros2_lockstep.py [--record] [--domain 42]

Starts ``ros2 launch pneumatic_twins aeromovel.launch.py real_time_factor:=0.0`` (lockstep is the
default; ``--record`` adds ``record:=DIR``, the recorder node), watches ``/clock`` with an rclpy
subscriber (clock QoS) and reports the wall time from the first tick to t = 240 s and the real-time
factor (sim s per wall s), then stops the launch (SIGINT, then its process group). Last line: JSON.
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help="add the recorder node (record:=DIR)")
    ap.add_argument("--domain", type=int, default=1 + os.getpid() % 101)
    ap.add_argument("--sim-s", type=float, default=240.0)
    a = ap.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(a.domain)
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    tmp = tempfile.mkdtemp(prefix="ros2_lockstep_")
    cmd = ["ros2", "launch", "pneumatic_twins", "aeromovel.launch.py", "real_time_factor:=0.0"]
    if a.record:
        cmd.append(f"record:={tmp}/bag")
    log = open(os.path.join(tmp, "launch.log"), "wb")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("rtf_watcher")
    state = {"first": None, "t": 0}

    def on_clock(msg):
        if state["first"] is None:
            state["first"] = time.monotonic()
        state["t"] = msg.clock.sec + msg.clock.nanosec * 1e-9

    node.create_subscription(Clock, "/clock", on_clock,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    cpu0 = os.times()
    try:
        deadline = time.monotonic() + 1800
        while state["t"] < a.sim_s and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        wall = time.monotonic() - state["first"]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        node.destroy_node()
        rclpy.shutdown()
    cpu1 = os.times()
    children_cpu = (cpu1.children_user + cpu1.children_system
                    - cpu0.children_user - cpu0.children_system)
    out = {"sim_s": round(state["t"], 3), "wall_s": round(wall, 2),
           "rtf_wall": round(state["t"] / wall, 2), "record": a.record,
           "graph_cpu_s": round(children_cpu, 2), "load_avg_1min": os.getloadavg()[0]}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
