"""Aeromovel field data: the CSV column mapping, and replay of a field run through the twin.

The data logger's CSV (``t_s`` + any of the columns below, SI units, absolute pressures in Pa) is
imported onto the twin's own topic names under ``/field`` (``twin_runtime.field.importer.import_csv``):

=================== ================================================ ========== =========
column              topic (under /field)                             type       unit
=================== ================================================ ========== =========
x                   /aeromovel/measured/position                     Float64    m
v                   /aeromovel/measured/speed                        Float64    m/s
a                   /aeromovel/measured/acceleration                 Float64    m/s^2
p1al                /aeromovel/measured/chamber1/pressure            Float64    Pa (abs)
p2al                /aeromovel/measured/chamber2/pressure            Float64    Pa (abs)
vp1, vp2, va1, va2  /aeromovel/valves/<name>/command                 Float64    0..1
ppu_mode            /aeromovel/ppu/mode                              String     push/pull/push_pull/off
blower_speed_radps  /aeromovel/blower/speed_command                  Float64    rad/s
brake_pressure_pa   /aeromovel/brake/pressure_command                Float64    Pa
=================== ================================================ ========== =========

A column may also be named by the twin topic itself (``/aeromovel/measured/speed``). The measured
signals are what the line's sensors give, so they are compared with the twin's measurement chain
(``/aeromovel/measured/...``, the ``aeromovel_sensors`` node) and also with the twin's true values
(``/aeromovel/vehicle/...``, ``/aeromovel/chamber*/pressure``). The commands, when the CSV has any,
replace the trip sequencer (``replay``): the twin then runs on the field run's inputs.
"""
from __future__ import annotations

from aeromovel_twin import topics as T

__all__ = ["MEASURED_COLUMNS", "COMMAND_COLUMNS", "COLUMNS", "STRING_COLUMNS", "COMMAND_SOURCE",
           "replay_spec", "columns_for", "import_csv", "replay"]

#: CSV column -> twin topic (measured chain); imported under /field
MEASURED_COLUMNS = {
    "x": T.MEASURED_POSITION,
    "v": T.MEASURED_SPEED,
    "a": T.MEASURED_ACCELERATION,
    "p1al": T.MEASURED_P1AL,
    "p2al": T.MEASURED_P2AL,
}
#: CSV column -> the plant's command topic (the Inputs field names of aeromovel_twin.model.plant)
COMMAND_COLUMNS = dict(T.COMMANDS)
COLUMNS = {**MEASURED_COLUMNS, **COMMAND_COLUMNS}
STRING_COLUMNS = tuple(T.STRING_COMMANDS)
#: the node(s) whose commands the field commands replace
COMMAND_SOURCE = ("aeromovel_trip_sequencer",)

#: what each column measures or commands (the units it may declare: twin_runtime.field.importer.UNITS)
QUANTITIES = {"x": "position", "v": "speed", "a": "acceleration", "p1al": "pressure_abs",
              "p2al": "pressure_abs", "vp1": "opening", "vp2": "opening", "va1": "opening",
              "va2": "opening", "ppu_mode": "text", "blower_speed_radps": "angular_speed",
              "brake_pressure_pa": "pressure"}

_TRUE = {"x": T.POSITION, "v": T.SPEED, "a": T.ACCELERATION, "p1al": T.P1AL, "p2al": T.P2AL}
_UNITS = {"x": "m", "v": "m/s", "a": "m/s^2", "p1al": "Pa", "p2al": "Pa"}
_LABELS = {"x": "position x", "v": "speed v", "a": "acceleration a",
           "p1al": "chamber 1 pressure p1al (abs)", "p2al": "chamber 2 pressure p2al (abs)"}


def _signals():
    from twin_runtime.field.replay import Signal
    return tuple(Signal(k, MEASURED_COLUMNS[k], _TRUE[k], _UNITS[k], _LABELS[k])
                 for k in MEASURED_COLUMNS)


def command_rules(p=None) -> dict:
    """{column: CommandRule}: what the plant applies (``aeromovel_twin.model.plant.sanitize_inputs``
    for the parameter set ``p``, default AeromovelParams()): valve openings in [0, 1] (clamped),
    the blower speed in [0, blower.omega_max_radps], the brake pressure in
    [0, brake.max_pressure_pa] (clamped), ``ppu_mode`` one of push, pull, off (``push_pull`` needs
    two PPUs; anything else is rejected and the previous mode kept)."""
    from twin_runtime.field.importer import CommandRule
    from aeromovel_twin.model.params import AeromovelParams
    from aeromovel_twin.model.ppu import MODES
    p = p if p is not None else AeromovelParams()
    clamp = "clamps it into the range"
    rules = {k: CommandRule(0.0, 1.0, "", action=clamp) for k in ("vp1", "vp2", "va1", "va2")}
    rules["blower_speed_radps"] = CommandRule(0.0, p.blower.omega_max_radps, "rad/s", action=clamp)
    rules["brake_pressure_pa"] = CommandRule(0.0, p.brake.max_pressure_pa, "Pa", action=clamp)
    rules["ppu_mode"] = CommandRule(choices=tuple(MODES), rejected_choices=("push_pull",),
                                    action="keeps the previous mode")
    return rules


def _rules_of_built(built) -> dict:
    """{twin command topic: CommandRule} for the plant's resolved parameters in a built graph."""
    plant = getattr(built, "instances", {}).get("aeromovel_plant")
    rules = command_rules(getattr(plant, "params", None))
    return {COMMAND_COLUMNS[c]: r for c, r in rules.items()}


def replay_spec():
    """The Aeromovel ``twin_runtime.field.replay.ReplaySpec``: signals, command topics, trip sequencer."""
    from twin_runtime.field.replay import ReplaySpec
    return ReplaySpec(
        command_rules=_rules_of_built,
        columns={t: c for c, t in COMMAND_COLUMNS.items()},
        signals=_signals(), command_topics=tuple(COMMAND_COLUMNS.values()),
        command_source=COMMAND_SOURCE,
        # the plant's command watchdog (issue 7) off while field commands play: a data logger
        # records commands when they change, and a held command is no controller failure
        command_replay_sets=("aeromovel_plant.command_timeout_s=0.0",),
        align_signal="v",     # speed cross-correlation when no command was logged
        field_only_note="the field data have no command columns (vp1 ... brake_pressure_pa): the "
                        "twin ran its own trip sequencer (the paper's procedure, section 4.2) on "
                        "its own measured position, not the field run's commands")


def columns_for(header):
    """{column: topic} for the columns of a CSV header that are Aeromovel field signals (by key or
    by twin topic name), and the list of the others (besides t_s)."""
    by_topic = {t: t for t in COLUMNS.values()}
    mapping, unknown = {}, []
    for h in header:
        if h == "t_s":
            continue
        if h in COLUMNS:
            mapping[h] = COLUMNS[h]
        elif h in by_topic:
            mapping[h] = h
        else:
            unknown.append(h)
    return mapping, unknown


def import_csv(csv_path, bag_dir, prefix: str = "/field", *, units=None, time_base: str = "auto",
               pressure=None, params=None) -> dict:
    """Import an Aeromovel data-logger CSV (the columns above) to a bag under ``prefix``.

    Columns that are not Aeromovel signals are skipped and listed in the result's ``ignored``.
    ``units`` ({column: unit} or a YAML file; default the CSV's ``.units.yaml`` sidecar),
    ``time_base`` (auto, relative, epoch, offset), ``pressure`` (None: detect, 'gauge',
    'absolute'): ``twin_runtime.field.importer.import_csv``; ``params``: the AeromovelParams whose
    p_atm converts gauge pressures and whose limits check the commands (default: the shipped set).
    Raises ``twin_runtime.field.importer.FieldError`` (one line) for a bad file.
    """
    from twin_runtime.field.importer import FieldError, import_csv as _import
    from aeromovel_twin.model.params import AeromovelParams
    p = params if params is not None else AeromovelParams()
    header = _header(csv_path)
    mapping, unknown = columns_for(header)
    if not mapping:
        raise FieldError(f"{csv_path}: no Aeromovel column (expected t_s and any of "
                         f"{', '.join(COLUMNS)}; got {', '.join(header)})")
    types = {c: "string" for c, t in mapping.items() if t == T.COMMANDS["ppu_mode"]}
    types.update({c: "float" for c, t in mapping.items() if t != T.COMMANDS["ppu_mode"]})
    res = _import(csv_path, bag_dir, mapping, prefix, types=types, quantities=QUANTITIES,
                  units=units, time_base=time_base, pressure=pressure,
                  atmospheric_pa=p.gas.atmospheric_pressure_pa, command_rules=command_rules(p))
    res["ignored"] = unknown
    return res


def _header(csv_path):
    from twin_runtime.field.importer import _read_lines
    return _read_lines(str(csv_path), "t_s")[1]


def replay(graph="aeromovel", field_bag=None, out_dir=None, params_files=(), sets=(), **kw) -> dict:
    """Replay a field bag (``/field/aeromovel/...``) through the Aeromovel graph and compare.

    With command topics in the field bag the trip sequencer is replaced by the field commands
    (``twin_runtime.field.player``); without, the graph runs as it is (``report["mode"] == "graph"``).
    ``kw``: ``duration_s`` (default: the field run's length), ``start_s`` (the field time of the
    twin's t = 0, default 0), ``plots``, ``log_stream``. Returns the
    report dict (``twin_runtime.field.replay``), also in ``out_dir/report.json``.
    """
    from twin_runtime.field.replay import replay as _replay
    if field_bag is None or out_dir is None:
        raise TypeError("replay() needs field_bag and out_dir")
    return _replay(graph, field_bag, out_dir, params_files, sets, spec=replay_spec(), **kw)
