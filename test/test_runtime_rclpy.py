"""The rclpy backend: the no-ROS message, argument parsing, error translation; real rclpy if present."""
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from twin_runtime.backends import rclpy_backend as rb

HERE = Path(__file__).resolve().parent
try:
    import rclpy  # noqa: F401
    HAVE_RCLPY = True
except ImportError:
    HAVE_RCLPY = False


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(HERE), e.get("PYTHONPATH", "")])
    return e


def run_demo_main(*ros_args):
    return subprocess.run([sys.executable, str(HERE / "runtime_demo_nodes.py"), *ros_args],
                          capture_output=True, text=True, env=env(), timeout=60)


@pytest.mark.skipif(HAVE_RCLPY, reason="rclpy is importable here: the no-ROS path is not taken")
def test_without_rclpy_one_line_and_exit_2():
    proc = run_demo_main()
    assert proc.returncode == 2
    assert proc.stderr.strip() == rb.RCLPY_MISSING
    assert "source /opt/ros/jazzy/setup.bash" in rb.RCLPY_MISSING


def test_ros_params_from_args():
    argv = ["prog", "--ros-args", "--params-file", "a.yaml", "-r", "__node:=x", "-p",
            "k:=1.5", "--", "--params-file", "not_ros.yaml", "--ros-args", "--params-file",
            "b.yaml", "--param", "m.n:=abc"]
    files, pairs = rb.ros_params_from_args(argv)
    assert files == ["a.yaml", "b.yaml"]
    assert pairs == [("k", "1.5"), ("m.n", "abc")]


def test_attribution_names_the_file(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters: {use_sim_time: true}\n"
                 "demo_gain:\n  ros__parameters: {gain: 2.0}\n")
    got = rb.attribution(["x", "--ros-args", "--params-file", str(f), "-p", "gain:=1e3"],
                         "demo_gain")
    assert got["use_sim_time"] == (True, str(f))
    assert got["gain"] == (1000.0, rb.ROS_ARGS_P)
    with pytest.raises(rb.ParameterError):
        rb.attribution(["x", "--ros-args", "--params-file", str(tmp_path / "none.yaml")], "n")


def test_translate_rclpy_type_exception():
    # the text of rclpy.exceptions.InvalidParameterTypeException (Jazzy)
    exc = Exception("Trying to set parameter 'tick_s' to '2' of type 'INTEGER', expecting type "
                    "'DOUBLE': tick_s")
    err = rb.translate_parameter_exception(exc, "plant", {"tick_s": (2, "cfg.yaml")})
    assert err.line() == ("error: cfg.yaml: node 'plant': key 'tick_s' = 2: accepted type "
                          "DOUBLE, got INTEGER (write 2.0, not 2, for a float)")
    exc = Exception("Invalid parameter value (-1.0) for parameter. Reason: must be > 0: gain")
    err = rb.translate_parameter_exception(exc, "g", {})
    assert err.line() == "error: --ros-args: node 'g': key 'gain' = '-1.0': accepted must be > 0"


class _FakeRclpy:
    """Just enough of rclpy (same names and call pattern) to run spin_node without ROS."""

    def __init__(self, overrides, spin_exc="SIGINT"):
        self.calls = []
        fake = self

        class ParameterException(Exception):
            pass

        class InvalidParameterTypeException(ParameterException):
            pass

        class ExternalShutdownException(Exception):
            pass

        if spin_exc == "external":
            spin_exc = ExternalShutdownException

        class Param:
            def __init__(self, name, value):
                self.name, self.value = name, value

        class Context:
            def ok(self):
                return True

        class Node:
            def __init__(self, node_name, **kw):
                fake.calls.append(("Node", node_name))
                self.context = Context()
                self._name = node_name
                self._parameters = {"use_sim_time": Param("use_sim_time", False)}
                self._parameter_overrides = {k: Param(k, v) for k, v in overrides.items()}

            def get_name(self):
                return self._name

            def get_namespace(self):
                return "/"

            def get_logger(self):
                return types.SimpleNamespace(
                    info=lambda text: fake.calls.append(("info", text)),
                    fatal=lambda text: fake.calls.append(("fatal", text)))

            def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
                if name in self._parameter_overrides:
                    v = self._parameter_overrides[name].value
                    if type(v) is not type(value):
                        raise InvalidParameterTypeException(
                            f"Trying to set parameter '{name}' to '{v}' of type 'STRING', "
                            f"expecting type 'DOUBLE': {name}")
                    value = v
                p = Param(name, value)
                self._parameters[name] = p
                return p

            def get_parameter(self, name):
                return self._parameters[name]

            def add_on_set_parameters_callback(self, callback):
                fake.calls.append(("add_on_set_parameters_callback",))

            def create_publisher(self, *a, **k):
                return types.SimpleNamespace(publish=lambda m: None)

            def create_subscription(self, *a, **k):
                return object()

            def create_timer(self, *a, **k):
                return object()

            def destroy_node(self):
                fake.calls.append(("destroy_node",))

        class SingleThreadedExecutor:
            def add_node(self, node):
                fake.calls.append(("add_node", node.get_name()))

            def spin_once(self, timeout_sec=None):
                fake.calls.append(("spin",))
                if spin_exc == "SIGINT":      # what the backend's handler does on Ctrl-C
                    import signal
                    rb.STOP.on_signal(signal.SIGINT, None)
                    rb.STOP.on_signal(signal.SIGINT, None)     # the repeat: ignored
                else:
                    raise spin_exc()

            def shutdown(self):
                fake.calls.append(("executor.shutdown",))

        self.modules = {
            "rclpy": types.SimpleNamespace(
                init=lambda args=None, signal_handler_options=None: fake.calls.append(
                    ("init", args, signal_handler_options)),
                try_shutdown=lambda: fake.calls.append(("try_shutdown",))),
            "rclpy.signals": types.SimpleNamespace(
                SignalHandlerOptions=types.SimpleNamespace(NO="NO", ALL="ALL")),
            "rclpy.node": types.SimpleNamespace(Node=Node),
            "rclpy.executors": types.SimpleNamespace(
                SingleThreadedExecutor=SingleThreadedExecutor,
                ExternalShutdownException=ExternalShutdownException),
            "rclpy.exceptions": types.SimpleNamespace(ParameterException=ParameterException),
        }
        self.ExternalShutdownException = ExternalShutdownException


def _spin_with_fake(monkeypatch, cls, overrides, argv=("prog",), spin_exc="SIGINT"):
    import signal
    fake = _FakeRclpy(overrides, spin_exc)
    for name, mod in fake.modules.items():
        monkeypatch.setitem(sys.modules, name, mod)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return fake, rb.spin_node(cls, "demo_gain", list(argv))
    finally:      # spin_node installs its SIGINT / SIGTERM handlers: not pytest's
        for s, h in saved.items():
            signal.signal(s, h)


def test_spin_node_flow_and_clean_shutdown(monkeypatch):
    """rclpy's signal handlers off (ours note the first SIGINT, the repeat is ignored); the
    loop ends on the request; the node ends in order; exit 0. An external shutdown: exit 0 too."""
    monkeypatch.syspath_prepend(str(HERE))
    from runtime_demo_nodes import DemoGainNode
    fake, status = _spin_with_fake(monkeypatch, DemoGainNode, {"gain": 2.0})
    assert status == 0 and rb.STOP.reason == "SIGINT"
    assert fake.calls[0] == ("init", ["prog"], "NO")
    names = [c[0] for c in fake.calls]
    assert names == ["init", "Node", "add_on_set_parameters_callback", "add_node", "spin",
                     "executor.shutdown", "info", "destroy_node", "try_shutdown"]
    assert ("info", "stopping (SIGINT)") in fake.calls
    fake, status = _spin_with_fake(monkeypatch, DemoGainNode, {}, spin_exc="external")
    assert status == 0 and ("try_shutdown",) in fake.calls


def test_spin_node_parameter_errors_exit_2(monkeypatch, capsys, tmp_path):
    monkeypatch.syspath_prepend(str(HERE))
    from runtime_demo_nodes import DemoGainNode
    f = tmp_path / "p.yaml"
    f.write_text("demo_gain:\n  ros__parameters: {gain: -1.0, gian: 1.0}\n")
    argv = ["prog", "--ros-args", "--params-file", str(f)]
    # a model range error, attributed to the file
    fake, status = _spin_with_fake(monkeypatch, DemoGainNode, {"gain": -1.0}, argv)
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {f}: node 'demo_gain': key 'gain' = -1.0: accepted > 0 (dimensionless)"
    assert ("try_shutdown",) in fake.calls and ("spin",) not in fake.calls
    # an undeclared key rclpy would silently ignore
    fake, status = _spin_with_fake(monkeypatch, DemoGainNode, {"gain": 2.0, "gian": 1.0}, argv)
    assert status == 2
    assert "key 'gian' = 1.0: unknown key" in capsys.readouterr().err
    # wrong type: declare_params checks it before rclpy does, with the local backend's words
    fake, status = _spin_with_fake(monkeypatch, DemoGainNode, {"gain": "big"})
    assert status == 2
    assert "key 'gain' = 'big': accepted a float, got a string" in capsys.readouterr().err


@pytest.mark.skipif(not HAVE_RCLPY, reason="rclpy not importable (source ROS 2 Jazzy to run)")
def test_real_rclpy_parameter_error(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("demo_source:\n  ros__parameters: {tick_s: 0.0}\n")
    proc = run_demo_main("--ros-args", "--params-file", str(f))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == (
        f"error: {f}: node 'demo_source': key 'tick_s' = 0.0: accepted > 0 s")


@pytest.mark.skipif(not HAVE_RCLPY, reason="rclpy not importable (source ROS 2 Jazzy to run)")
def test_real_rclpy_unknown_key(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("demo_source:\n  ros__parameters: {tick: 0.1}\n")
    proc = run_demo_main("--ros-args", "--params-file", str(f))
    assert proc.returncode == 2 and "key 'tick' = 0.1: unknown key" in proc.stderr


def test_composed_nodes_argument():
    """composed_graph's --nodes: name=executable items in graph order; a malformed one is named."""
    assert rb.parse_composed_nodes("a=x_plant,b=x_ctl,") == [("a", "x_plant"), ("b", "x_ctl")]
    with pytest.raises(ValueError, match="--nodes item 'b': accepted name=executable"):
        rb.parse_composed_nodes("a=x,b")
    with pytest.raises(ValueError, match="no node"):
        rb.parse_composed_nodes("")


def test_a_node_knows_it_was_started_by_ros2_launch(tmp_path):
    """Only a parent whose command line is ``[python] .../ros2 launch ...`` arms the
    end-with-the-launch signal (a node under ros2 run or a shell keeps running when its parent
    goes)."""
    import os
    if not os.path.exists(f"/proc/{os.getpid()}/cmdline"):
        pytest.skip("no /proc")
    script = tmp_path / "ros2"
    script.write_text("import time\ntime.sleep(30)\n")
    procs = {verb: subprocess.Popen([sys.executable, str(script), verb, "pneumatic_twins"])
             for verb in ("launch", "run")}
    try:
        import time
        deadline = time.monotonic() + 10
        def execed(p):          # past exec: its own command line, not pytest's
            try:
                return str(script).encode() in open(f"/proc/{p.pid}/cmdline", "rb").read()
            except OSError:
                return False
        while time.monotonic() < deadline and not all(map(execed, procs.values())):
            time.sleep(0.05)
        assert rb._launched_by_ros2_launch(procs["launch"].pid) is True
        assert rb._launched_by_ros2_launch(procs["run"].pid) is False
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
    assert rb._launched_by_ros2_launch(os.getpid()) is False                 # pytest
    assert rb._launched_by_ros2_launch(2 ** 22 + 12345) is False             # no such process


@pytest.mark.skipif(not HAVE_RCLPY, reason="rclpy not importable (source ROS 2 Jazzy to run)")
def test_publishing_after_the_context_is_shut_down_is_dropped_not_raised():
    """rclpy raises ``RCLError: publisher's context is invalid`` for a publish after shutdown
    (what a callback running during Ctrl-C used to hit); the backend's guarded publishers drop it."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=0)
    node = Node("guard_test", context=ctx, start_parameter_services=False)
    plain = node.create_publisher(Float64, "/guard_test/plain", 10)
    rb._guard_publishers(node)
    guarded = node.create_publisher(Float64, "/guard_test/guarded", 10)
    guarded.publish(Float64(data=1.0))
    rclpy.shutdown(context=ctx)
    guarded.publish(Float64(data=2.0))           # dropped
    with pytest.raises(Exception, match="context"):
        plain.publish(Float64(data=2.0))
    node.destroy_node()


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_lockstep_configuration_is_read_from_the_nodes_parameter_overrides():
    """rclpy keeps a node's launch parameters in ``_parameter_overrides`` (name -> Parameter):
    lockstep_config_of reads role, peers, timeouts from there, and is off without them."""
    from types import SimpleNamespace as NS
    from twin_runtime.clock import lockstep_config_of
    ov = {"lockstep_role": NS(value="clock"), "lockstep_peers": NS(value="a,b,,c"),
          "lockstep_timeout_s": NS(value=2.5)}
    cfg = lockstep_config_of(NS(_parameter_overrides=ov))
    assert (cfg.role, cfg.peers, cfg.timeout_s, cfg.start_timeout_s) == ("clock", ["a", "b", "c"], 2.5, 5.0)
    ov.update({"lockstep_optional": NS(value="/x,/y"), "duration_s": NS(value=12.0),
               "lockstep_composed": NS(value=True), "lockstep_start_timeout_s": NS(value=3.0)})
    cfg = lockstep_config_of(NS(_parameter_overrides=ov))
    assert (cfg.optional, cfg.duration_s, cfg.composed, cfg.start_timeout_s) == \
        (["/x", "/y"], 12.0, True, 3.0)
    assert lockstep_config_of(NS(_parameter_overrides={"lockstep_peers": NS(value=["x"])})).peers == ["x"]
    off = lockstep_config_of(object())
    assert off.role == "" and not off.peers and not off.enabled


def test_non_ros_args_are_what_rclpy_leaves_outside_the_ros_args_sections():
    """rclpy's remove_ros_args: a --ros-args section ends at '--' or at the end; argv[0] is the
    program."""
    argv = ["prog", "a", "--ros-args", "-p", "x:=1", "--", "b", "--ros-args", "-r", "__node:=n"]
    assert rb.non_ros_args(argv) == ["a", "b"]
    assert rb.non_ros_args(["prog", "--ros-args", "--params-file", "f.yaml"]) == []


@pytest.mark.parametrize("argv,bad", [
    (["--bogus"], "--bogus"),
    (["--ros-args", "-p", "vehicle.mass_kg:=10.9", "--", "extra"], "extra"),
])
def test_a_node_executable_refuses_an_unknown_argument_with_one_line_and_exit_2(argv, bad):
    """The installed aeromovel_plant executable (as ros2 run starts it; no ROS needed: the
    arguments are checked before rclpy is looked for): an argument outside --ros-args is named
    in one line with what is accepted, exit 2, no traceback; -h prints that usage, exit 0."""
    exe = Path(sys.executable).parent / "aeromovel_plant"
    if not exe.exists():
        pytest.skip(f"{exe} not installed (pip install -e .)")
    proc = subprocess.run([str(exe), *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == "", proc
    assert proc.stderr.strip().splitlines() == [
        f"error: node 'aeromovel_plant': unknown argument '{bad}'; accepted: ROS arguments only "
        "(--ros-args -p key:=value, --params-file FILE, -r from:=to, ...; -h for this line)"]
    proc = subprocess.run([str(exe), "-h"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("usage: aeromovel_plant ")


def test_the_composed_executable_accepts_its_nodes_option_and_refuses_another():
    """composed_graph --nodes ... --bogus: the unknown one named, exit 2; --nodes itself is its
    own option, not refused."""
    code = "from twin_runtime.backends.rclpy_backend import composed_main; composed_main()"
    proc = subprocess.run([sys.executable, "-c", code, "--nodes", "a=aeromovel_plant", "--bogus"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith(
        "error: node 'composed_graph': unknown argument '--bogus'; accepted: ")
