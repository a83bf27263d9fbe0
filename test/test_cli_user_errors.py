"""One user-input error class (``twin_spec.errors.ParameterError``) and its one handling: every
``pneumatic-twins`` subcommand, the stand-alone anti-stall CLI and the node executables turn it, and
each subclass of it, into exit status 2 with one ``error: ...`` line and no traceback."""
import argparse
import importlib
import subprocess
import sys

import pytest

import twin_runtime.cli as rt_cli
from twin_spec.errors import ParameterError

#: the modules that define the subclasses (the user-input errors of each room)
_MODULES = ("twin_runtime.params", "twin_runtime.field.replay", "twin_runtime.field.calibrate",
            "twin_runtime.field.importer", "twin_runtime.field.generate", "twin_runtime.bag.reader",
            "twin_runtime.bag.recover")


def _subclasses():
    for m in _MODULES:
        importlib.import_module(m)
    out, todo = [], [ParameterError]
    while todo:
        c = todo.pop()
        out.append(c)
        todo.extend(c.__subclasses__())
    return sorted(set(out), key=lambda c: c.__name__)


def _leaves(parser, path=()):
    """(argv path, leaf parser) of every subcommand that runs something."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield list(path), parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaves(sub, (*path, name))


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: "), err
    return lines[0]


def test_there_is_one_class_and_the_old_names_are_it():
    import twin_spec
    from twin_runtime import params
    from aeromovel_twin.model import params as aero_params
    from antistall_twin.model import params as as_params
    assert twin_spec.ParameterError is params.ParameterError is ParameterError
    assert aero_params.ParameterError is as_params.ParameterError is ParameterError
    assert issubclass(ParameterError, ValueError) and ParameterError.exit_code == 2


def test_the_short_form_of_a_model_is_placed_in_its_file_and_node():
    from twin_runtime.params import BUILTIN_DEFAULT, model_error_to_parameter_error
    exc = ParameterError("vehicle.mass_kg", -5.0, "> 0 kg")
    assert str(exc) == "key 'vehicle.mass_kg' = -5.0: accepted > 0 kg"
    placed = model_error_to_parameter_error(exc, "aeromovel_plant",
                                            {"vehicle.mass_kg": (-5.0, "/tmp/p.yaml")})
    assert placed.line() == ("error: /tmp/p.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = "
                             "-5.0: accepted > 0 kg")
    unset = model_error_to_parameter_error(exc, "aeromovel_plant", {})
    assert unset.file == BUILTIN_DEFAULT and unset.node == "aeromovel_plant"
    assert model_error_to_parameter_error(placed, "other", {}) is placed


@pytest.mark.parametrize("cls", _subclasses(), ids=lambda c: c.__name__)
def test_every_subcommand_maps_the_error_and_each_subclass_to_exit_2_one_line(cls, capsys,
                                                                              monkeypatch):
    """Each subcommand's argv through the real parser tree (its arguments made optional), its
    handler replaced by one that raises ``cls``: main() says one line, exit status 2."""
    parser = rt_cli.build_parser()
    leaves = list(_leaves(parser))
    assert len(leaves) >= 12
    for path, leaf in leaves:
        for a in leaf._actions:
            a.required = False
            if not a.option_strings and a.nargs not in ("?", "*"):
                a.nargs = "?"

        def raiser(args, _p=" ".join(path)):
            raise cls(f"{_p}: a bad input\nsecond line")
        leaf.set_defaults(func=raiser)
    monkeypatch.setattr(rt_cli, "build_parser", lambda: parser)
    for path, _ in leaves:
        assert rt_cli.main(path) == 2, path
        out, err = capsys.readouterr()
        assert out == ""
        assert _one_line(err) == f"error: {' '.join(path)}: a bad input second line"


def test_the_standalone_antistall_cli_maps_it_to_exit_2_one_line(capsys, monkeypatch):
    from antistall_twin import cli as as_cli
    from antistall_twin.analysis import report

    def bad(p, xi=None):
        raise ParameterError("actuator.xi", -3.0, ">= 0 N s/m")
    monkeypatch.setattr(report, "analyze", bad)
    assert as_cli.main(["analyze"]) == 2
    assert _one_line(capsys.readouterr().err) == "error: key 'actuator.xi' = -3.0: accepted >= 0 N s/m"


def test_the_composed_node_executable_maps_a_graph_error_to_exit_2_one_line():
    proc = subprocess.run([sys.executable, "-c", "from twin_runtime.backends.rclpy_backend import "
                           "composed_main; composed_main()", "--nodes", "a=no_such_executable"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "unknown executable 'no_such_executable'" in _one_line(proc.stderr)


def test_a_node_executable_maps_a_models_error_to_exit_2_one_line(capsys):
    """On rclpy (the ROS 2 stage): a node whose model refuses a value ends with the placed line."""
    pytest.importorskip("rclpy", reason="rclpy not importable (source ROS 2 Jazzy to run)")
    from twin_runtime.backends.rclpy_backend import spin_node

    class Refuses:
        def __init__(self, node):
            raise ParameterError("gains.kp", -1.0, "> 0 1/s")
    assert spin_node(Refuses, "refuses", ["refuses"]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line == "error: (built-in default): node 'refuses': key 'gains.kp' = -1.0: accepted > 0 1/s"


def test_a_ros_args_p_override_of_an_implausible_value_names_its_source_in_the_hint(capfd):
    """On rclpy (the ROS 2 stage): ``--ros-args -p mass_kg:=10.9`` (tonnes typed as kg)
    gives the hint line with the one label of that source, ``--ros-args -p:`` (it read
    ``None:`` before the backend handed its attribution to the declaration)."""
    pytest.importorskip("rclpy", reason="rclpy not importable (source ROS 2 Jazzy to run)")
    from dataclasses import dataclass
    from twin_spec import Section, param
    from twin_runtime.backends.rclpy_backend import spin_node
    from twin_runtime.params import declare_params

    @dataclass(frozen=True)
    class Vehicle(Section):
        """A vehicle.

        mass_kg: the mass [kg].
        """
        _name = "vehicle"
        mass_kg: float = param(10922.0, 0.0, 1e6, unit="kg", typical=(1000.0, 20000.0))

    class Hinted:
        def __init__(self, node):
            declare_params(node, Vehicle())
            raise ParameterError("vehicle.stop", 1.0, "the test's end")     # ends the spin: 2
    assert spin_node(Hinted, "hinted", ["hinted", "--ros-args", "-p", "mass_kg:=10.9"]) == 2
    err = capfd.readouterr().err
    (hint,) = [ln for ln in err.splitlines() if "hint:" in ln]
    assert "None:" not in hint
    assert "--ros-args -p: hint: key 'mass_kg' = 10.9 kg is outside what such a system has" \
        in hint and "x 1000 gives 10900 kg: tonnes" in hint


def test_a_cross_field_refusal_names_the_key_set_on_the_command_line():
    """Trial 3, 9: ``--set antistall_valve.valve.y_crack=2.0`` (the shipped file sets y_full):
    the one line names y_crack, its value and its source, bounded by y_full's value."""
    from cli_helpers import run_cli
    r = run_cli("run", "antistall", "--duration", "0.1", "--set", "antistall_valve.valve.y_crack=2.0")
    assert r.returncode == 2
    assert _one_line(r.stderr) == ("error: --set: node 'antistall_valve': key 'valve.y_crack' = 2.0: "
                                   "accepted < valve.y_full = 0.009 m")


def test_a_refused_implausible_value_gives_its_hint_once_in_the_error_line():
    """Trial 3, 9: p2_0 = 5.0 (bar typed for Pa) fails p2_0 > pH_0: the hint is said once, inside
    the one error line, not also as a warning before it."""
    from cli_helpers import run_cli
    r = run_cli("run", "antistall", "--duration", "0.1", "--set",
                "antistall_plant.operating_point.p2_0=5.0")
    assert r.returncode == 2
    line = _one_line(r.stderr)
    assert line.startswith("error: --set: node 'antistall_plant': key 'operating_point.p2_0' = 5.0: "
                           "accepted > operating_point.pH_0 = 101325 Pa abs (hint: ")
    assert r.stderr.count("hint:") == 1 and "x 1e5 gives 500000 Pa abs: bar typed?" in line
    # a valid implausible value is still said (once), the run goes on
    r = run_cli("run", "antistall", "--duration", "0.1", "--quiet", "--set",
                "antistall_plant.actuator.S_C=40.0")
    assert r.returncode == 0 and r.stderr.count("hint:") == 1
    assert "[antistall_plant]: --set: hint: key 'actuator.S_C' = 40 m^2" in r.stderr
