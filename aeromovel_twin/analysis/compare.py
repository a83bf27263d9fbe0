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

_TRUE = {"x": T.POSITION, "v": T.SPEED, "a": T.ACCELERATION, "p1al": T.P1AL, "p2al": T.P2AL}
_UNITS = {"x": "m", "v": "m/s", "a": "m/s^2", "p1al": "Pa", "p2al": "Pa"}
_LABELS = {"x": "position x", "v": "speed v", "a": "acceleration a",
           "p1al": "chamber 1 pressure p1al (abs)", "p2al": "chamber 2 pressure p2al (abs)"}


def _signals():
    from twin_runtime.field.replay import Signal
    return tuple(Signal(k, MEASURED_COLUMNS[k], _TRUE[k], _UNITS[k], _LABELS[k])
                 for k in MEASURED_COLUMNS)


def replay_spec():
    """The Aeromovel ``twin_runtime.field.replay.ReplaySpec``: signals, command topics, trip sequencer."""
    from twin_runtime.field.replay import ReplaySpec
    return ReplaySpec(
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


def import_csv(csv_path, bag_dir, prefix: str = "/field") -> dict:
    """Import an Aeromovel data-logger CSV (the columns above) to a bag under ``prefix``.

    Columns that are not Aeromovel signals are skipped and listed in the result's ``ignored``.
    Raises ``twin_runtime.field.importer.FieldError`` (one line) for a bad file.
    """
    from twin_runtime.field.importer import FieldError, import_csv as _import, read_csv_table
    header = read_csv_table(csv_path)[0]
    mapping, unknown = columns_for(header)
    if not mapping:
        raise FieldError(f"{csv_path}: no Aeromovel column (expected t_s and any of "
                         f"{', '.join(COLUMNS)}; got {', '.join(header)})")
    types = {c: "string" for c, t in mapping.items() if t == T.COMMANDS["ppu_mode"]}
    types.update({c: "float" for c, t in mapping.items() if t != T.COMMANDS["ppu_mode"]})
    res = _import(csv_path, bag_dir, mapping, prefix, types=types)
    res["ignored"] = unknown
    return res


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
