"""Helpers of the tests that run under a real ROS 2 (test_ros2_*.py): skip reasons, a domain id of
our own, processes that are always stopped by their process group, the ``ros2`` CLI.

Every process is started with ``start_new_session=True`` (its own process group, SIGINT not
ignored) and stopped by :func:`stop`: SIGINT to its PID (``ros2 launch`` forwards it to its nodes),
then, after a timeout, SIGINT / SIGTERM / SIGKILL to the whole group, so that no node outlives a
test (``ros2 run`` does not forward signals: the group is signalled).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def ros_skip_reason():
    """None when rclpy, the ros2 CLI and the built pneumatic_twins package are usable, else one
    line saying what is missing."""
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return "rclpy not importable: source ROS 2 Jazzy (see README, 'In a ROS 2 Jazzy workspace')"
    if shutil.which("ros2") is None:
        return "the ros2 command is not on PATH: source ROS 2 Jazzy"
    try:
        from ament_index_python.packages import get_package_prefix
        get_package_prefix("pneumatic_twins")
    except Exception:  # noqa: BLE001 - PackageNotFoundError, or no ament index at all
        return ("pneumatic_twins is not built in a sourced workspace "
                "(colcon build; source install/setup.bash)")
    return None


_DOMAIN = None


def domain_id() -> int:
    """A ROS_DOMAIN_ID for this test process: PYTEST_ROS_DOMAIN_ID (else from the PID: 1..101),
    plus the pytest-xdist worker's number (gw0: +0, gw1: +1, ...), so that workers running ROS
    tests at once never see each other's nodes and topics (a domain is 0..101 here: wrapped)."""
    global _DOMAIN
    if _DOMAIN is None:
        base = int(os.environ.get("PYTEST_ROS_DOMAIN_ID", 1 + os.getpid() % 101))
        worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
        k = int(worker[2:]) if worker[:2] == "gw" and worker[2:].isdigit() else 0
        _DOMAIN = 1 + (base - 1 + k) % 101
    return _DOMAIN


def require_ros() -> None:
    """At the top of a test_ros2_*.py module: skip the whole file with one reason line without a
    usable ROS 2 (the plain suite passes anywhere), else put this process's own rclpy in the
    run's domain. The module also imports :func:`daemon_stopped`."""
    reason = ros_skip_reason()
    if reason is not None:
        pytest.skip(reason, allow_module_level=True)
    os.environ["ROS_DOMAIN_ID"] = str(domain_id())


@pytest.fixture(scope="module", autouse=True)
def daemon_stopped():
    """The ros2 daemon of our domain stopped after the module's tests (imported by each module)."""
    yield
    stop_daemon()


def ros_env(**extra) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id())
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    env.update({k: str(v) for k, v in extra.items()})
    return env


def start(args, log_path, extra_env=None, **kw) -> subprocess.Popen:
    """Start a process in a new session, stdout+stderr to ``log_path`` (``extra_env``: more
    environment variables)."""
    fh = open(log_path, "wb")
    try:
        return subprocess.Popen(list(map(str, args)), stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=ros_env(**(extra_env or {})),
                                start_new_session=True, **kw)
    finally:
        fh.close()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> int:
    """SIGINT to the process, wait; then the whole group: SIGINT, SIGTERM, SIGKILL. Returns the
    exit status of the process (None if it had to be killed and never reported)."""
    pgid = proc.pid  # start_new_session: the group id is the PID
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pass
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if not _group_alive(pgid):
            break
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + 5.0
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.05)
    try:
        return proc.wait(5.0)
    except subprocess.TimeoutExpired:
        return None


@contextmanager
def running(args, log_path, **kw):
    """``with running([...], log) as proc:`` the process is stopped (group too) on exit."""
    proc = start(args, log_path, **kw)
    try:
        yield proc
    finally:
        stop(proc)


def ros2(*args, timeout=60, check=True) -> subprocess.CompletedProcess:
    """One ``ros2`` CLI call in our domain (its own session; killed by group on timeout)."""
    proc = subprocess.Popen(["ros2", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ros_env(),
                            start_new_session=True, stdin=subprocess.DEVNULL)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        stop(proc, 2.0)
        out, err = proc.communicate()
        raise AssertionError(f"ros2 {' '.join(map(str, args))}: no answer within {timeout} s\n"
                             f"{out}\n{err}") from None
    res = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    if check and res.returncode != 0:
        raise AssertionError(f"ros2 {' '.join(map(str, args))} exited {res.returncode}:\n"
                             f"{out}\n{err}")
    return res


def stop_daemon():
    subprocess.run(["ros2", "daemon", "stop"], env=ros_env(), capture_output=True, timeout=30,
                   start_new_session=True)


def launch_files():
    """Every launch file of the package (launch/*.launch.py), by file name."""
    return sorted(p.name for p in (ROOT / "launch").glob("*.launch.py"))


# ---------------------------------------------------------------------------------------------
# nodes of the lockstep race test (test_ros2_lockstep.py), started as ros_helpers:Class by
# composed_graph under ros2 launch

RACE_X, RACE_Y, RACE_SEEN = "/race/x", "/race/y", "/race/seen_y"


def late(publish, delay_s: float):
    """``publish`` made to reach DDS ``delay_s`` after each call returns, in call order (a worker
    thread): a writer whose messages arrive after messages other writers send later."""
    import queue
    import threading
    pending = queue.Queue()

    def work():
        while True:
            due, msg = pending.get()
            time.sleep(max(0.0, due - time.monotonic()))
            try:
                publish(msg)
            except Exception:  # noqa: BLE001 - the context is gone at the end: nothing to send
                return
    threading.Thread(target=work, daemon=True).start()
    return lambda msg: pending.put((time.monotonic() + delay_s, msg))


class RaceClock:
    """A clock source whose outputs reach DDS ``delay_s`` late: step k publishes x = k on
    RACE_X, and the last y it has received (the participant's answer to step k-1) on RACE_SEEN."""

    def __init__(self, node):
        from twin_runtime.clock import ClockSource
        from twin_runtime.msg import Float64
        from twin_runtime.params import declare_params
        p = declare_params(node, {"tick_s": 0.05, "real_time_factor": 0.0, "delay_s": 0.03})
        self.k, self.y, self.Float64 = 0, 0.0, Float64
        self.x_pub = node.create_publisher(Float64, RACE_X, 10)
        self.seen_pub = node.create_publisher(Float64, RACE_SEEN, 10)
        for pub in (self.x_pub, self.seen_pub):
            pub.publish = late(pub.publish, p["delay_s"])
        node.create_subscription(Float64, RACE_Y, self._on_y, 10)
        self.clock = ClockSource(node, p["tick_s"], self._step, p["real_time_factor"])

    def _on_y(self, msg):
        self.y = msg.data

    def _step(self, t_ns):
        self.k += 1
        self.x_pub.publish(self.Float64(data=float(self.k)))
        self.seen_pub.publish(self.Float64(data=self.y))


class RaceEcho:
    """A participant whose answers reach DDS ``delay_s`` late: every tick (a sim-time timer) it
    publishes on RACE_Y the last x it has received."""

    def __init__(self, node):
        from twin_runtime.msg import Float64
        from twin_runtime.params import declare_params
        p = declare_params(node, {"tick_s": 0.05, "delay_s": 0.03})
        self.x, self.Float64 = 0.0, Float64
        node.create_subscription(Float64, RACE_X, self._on_x, 10)
        self.pub = node.create_publisher(Float64, RACE_Y, 10)
        self.pub.publish = late(self.pub.publish, p["delay_s"])
        node.create_timer(p["tick_s"], self._tick)

    def _on_x(self, msg):
        self.x = msg.data

    def _tick(self):
        self.pub.publish(self.Float64(data=self.x))
