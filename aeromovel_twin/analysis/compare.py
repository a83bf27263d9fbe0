"""Aeromovel field data: the CSV column mapping, and replay of a field run through the twin.

The data logger's CSV (``t_s`` + any of the columns of :data:`MEASURED_COLUMNS` and
:data:`COMMAND_COLUMNS`, SI units, absolute pressures in Pa) is imported onto the twin's own topic
names under ``/field`` (``twin_runtime.field.importer.import_csv``); docs/replay.md ("The CSV
format") has the table of columns, topics, types and units. A column may also be named by the twin topic itself (``/aeromovel/measured/speed``). The measured
signals are what the line's sensors give, so they are compared with the twin's measurement chain
(``/aeromovel/measured/...``, the ``aeromovel_sensors`` node) and also with the twin's true values
(``/aeromovel/vehicle/...``, ``/aeromovel/chamber*/pressure``). The commands, when the CSV has any,
replace the trip sequencer (``replay``): the twin then runs on the field run's inputs.
"""
from __future__ import annotations

from aeromovel_twin import topics as T

__all__ = ["MEASURED_COLUMNS", "COMMAND_COLUMNS", "COLUMNS", "STRING_COLUMNS", "COMMAND_SOURCE",
           "MAX_RUN_S", "plausibility", "replay_spec", "columns_for", "import_csv", "replay"]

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


#: the longest field run [s] the import, replay and calibrate take without --force / --duration:
#: an hour, 15 of the paper's 240 s round trips (a logger left running for a day is a mistake to
#: be cut, not a run to simulate for hours)
MAX_RUN_S = 3600.0
#: the logger's sample rate accepted at import [1/s]: the measurement chain samples at 20 Hz
#: (tick 0.05 s); a log slower than 1 Hz cannot show a 2 s brake ramp
RATE_HZ = (1.0, 1.0e4)
#: speed / position and acceleration / speed scale within this band: the same units
SCALE_BAND = (0.7, 1.4)
#: margin on the line's ends for x [m] (buffers, the station stops' overshoot)
LINE_MARGIN_M = 20.0


def _scale_of(t_y, y, t_d, d):
    """The factor k with y(t) - y(t0) ~ k * integral of d: the unit scale of d against y
    (v against x, a against v), least squares on the integrals (which average the encoder's
    quantisation out); None when y hardly moves."""
    import numpy as np
    if t_y.size < 10 or t_d.size < 10:
        return None
    t0 = max(t_y[0], t_d[0])
    t1 = min(t_y[-1], t_d[-1])
    ty = t_y[(t_y >= t0) & (t_y <= t1)]
    if ty.size < 10:
        return None
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t_d))])
    D = np.interp(ty, t_d, cum) - np.interp(t0, t_d, cum)
    Y = np.interp(ty, t_y, y) - np.interp(t0, t_y, y)
    if float(np.max(np.abs(Y))) < 1e-9 or float(D @ D) == 0.0:
        return None
    return float(D @ Y) / float(D @ D)


def _unit_hint(col, k, known):
    """'km/h? declare `v: km/h`' when 1/k (the factor the column is too large by) matches a unit."""
    for unit, factor in known:
        if abs(k * factor - 1.0) < 0.15:
            return f"{unit}? declare `{col}: {unit}` in the units file"
    return f"check the units of {col}"


def _sign_hint(col, of, y, moves):
    """The hint for a column whose sign is against the derivative of ``of`` (v against dx/dt):
    which of the two runs against the twin, whose first trip goes from Gasometro to Fazenda
    (x increasing, v > 0)."""
    import numpy as np
    moved = np.flatnonzero(np.abs(y - y[0]) > moves)
    if moved.size and y[moved[0]] < y[0]:
        return (f"'{of}' decreases on the first move while the twin's x increases (Gasometro -> "
                f"Fazenda) and '{col}' agrees with the twin: is x measured from the other end "
                "(Fazenda), or its sign reversed?")
    return (f"'{col}' has its sign reversed ('{of}' increases on the first move, as the twin's "
            "x does from Gasometro to Fazenda)")


def plausibility(p=None):
    """The :class:`twin_runtime.field.importer.Plausibility` of an Aeromovel run for the
    parameter set ``p`` (default AeromovelParams()): the checks, their thresholds
    (:data:`MAX_RUN_S`, :data:`RATE_HZ`, :data:`LINE_MARGIN_M`, :data:`SCALE_BAND`) and messages
    are the table of docs/replay.md, "Plausibility"."""
    import math

    import numpy as np
    from twin_runtime.field.importer import Plausibility
    from aeromovel_twin.model.params import AeromovelParams
    p = p if p is not None else AeromovelParams()
    lo_x = p.line.pipe_end_gasometro_m - LINE_MARGIN_M
    hi_x = p.line.pipe_end_fazenda_m + LINE_MARGIN_M
    length = p.line.pipe_end_fazenda_m - p.line.pipe_end_gasometro_m
    p_atm = p.gas.atmospheric_pressure_pa
    dp_max = p.blower.pressure_max_pa
    a_max = (2.0 * dp_max * p.vehicle.piston_area_m2 / p.vehicle.mass_kg
             + p.gas.gravity_mps2 * (p.adhesion.friction_coefficient
                                     + math.sin(math.radians(p.line.ramp_slope_deg))))

    def check(series, where=None):
        at = where or (lambda c, k: f"t = {series[c][0][k]:.6g} s")
        out = []
        if "x" in series:
            t, x = series["x"]
            xmin, xmax = float(np.min(x)), float(np.max(x))
            if xmin < lo_x or xmax > hi_x:
                travel = xmax - xmin
                hint = next((f"{u}? declare `x: {u}` in the units file"
                             for u, f in (("mm", 1e-3), ("cm", 1e-2))
                             if lo_x <= xmin * f and xmax * f <= hi_x and travel * f > 1.0),
                            "check the units and the origin of x (m from Gasometro)")
                from twin_runtime.field.importer import _fmt_big
                out.append(f"column 'x' spans {_fmt_big(xmin)} .. {_fmt_big(xmax)} m "
                           f"({_fmt_big(travel)} m of travel) but the line is {length:g} m long "
                           f"({lo_x:g} .. {hi_x:g} m with the margins): {hint}")
        # v against dx/dt (x moving > 1 m), a against dv/dt (v moving > 0.5 m/s)
        for c, of, moves, what, units in (
                ("v", "x", 1.0, "speed from dx/dt of x", (("km/h", 3.6), ("mm/s", 1000.0))),
                ("a", "v", 0.5, "acceleration from dv/dt of v", (("g", 1.0 / 9.80665),))):
            k = _scale_of(*series[of], *series[c]) if of in series and c in series and not out \
                else None
            if k is not None and not SCALE_BAND[0] <= 1.0 / k <= SCALE_BAND[1] and \
                    float(np.ptp(series[of][1])) > moves:
                hint = (_sign_hint(c, of, series[of][1], moves) if c == "v" else
                        f"'{c}' has its sign reversed") if k < 0 else _unit_hint(c, k, units)
                out.append(f"column '{c}' is {1.0 / k:.4g} x the {what}: " + hint)
        if "a" in series and not out and series["a"][1].size:
            a99 = float(np.percentile(np.abs(series["a"][1]), 99))
            if a99 > 3.0 * a_max:
                out.append(f"column 'a': |a| reaches {a99:.4g} m/s^2 (99th percentile), more than "
                           f"3 x the {a_max:.3g} m/s^2 the line can give a {p.vehicle.mass_kg:g} kg "
                           "vehicle (2 x blower pressure x piston area / mass + g (adhesion + "
                           "slope)): check the unit of a")
        for c in ("p1al", "p2al"):
            if c not in series:
                continue
            y = series[c][1]
            far = np.abs(y - p_atm) > 3.0 * dp_max
            if far.any():
                k = int(np.argmax(far))          # the first sample that far
                n = int(far.sum())
                dropout = y[k] == 0.0 or abs(y[k] + p_atm) < 1.0    # 0 written absolute / gauge
                out.append(f"column '{c}' reaches {y[k]:.6g} Pa absolute at {at(c, k)}"
                           + (f" (and {n - 1} more samples)" if n > 1 else "")
                           + f", {abs(y[k] - p_atm):.4g} Pa from the atmosphere ({p_atm:g} Pa); "
                           f"the blower makes at most {dp_max:g} Pa: "
                           + ("a sensor dropout written as 0? leave those cells empty (no "
                              "sample)" if dropout else
                              "check its unit and reference (gauge/absolute)"))
        return out

    return Plausibility(MAX_RUN_S, RATE_HZ[0], RATE_HZ[1], check)


#: the field log's first sample counts as the twin's start (at rest at Gasometro) within these
#: (the encoder resolves 3.2 cm; a vehicle stopped at the station is within a metre of its mark)
START_X_TOL_M = 5.0
START_V_TOL_MPS = 0.3


def start_check(first, p=None):
    """The replay's start check (``ReplaySpec.start_check``): ``first`` {signal: (field t [s],
    field value, twin value)} of the log's first samples. A field log must start where the twin
    starts, at rest at x = the twin's x(0) (docs/replay.md); else one line naming the first
    sample's x and v and what to do (log from the start, ``--start``, the origin/sign of x)."""
    from aeromovel_twin.model.params import AeromovelParams
    p = p if p is not None else AeromovelParams()
    x, v = first.get("x"), first.get("v")
    bad_x = x is not None and abs(x[1] - x[2]) > START_X_TOL_M
    bad_v = v is not None and abs(v[1] - v[2]) > START_V_TOL_MPS
    if not (bad_x or bad_v):
        return None
    t0 = (x or v)[0]
    got = ", ".join(([f"x = {x[1]:.5g} m"] if x else []) + ([f"v = {v[1]:.4g} m/s"] if v else
                                                              ["v not logged"]))
    twin = ", ".join(([f"x = {x[2]:.5g} m"] if x else []) + ([f"v = {v[2]:.3g} m/s"] if v else []))
    if bad_v:
        todo = ("the log starts mid-run (the vehicle moving): log from before the run's start, "
                "the vehicle at rest at the station (the twin cannot start moving; --start S "
                "only moves the twin's t = 0 later into the log)")
    elif abs(x[1] - (p.line.fazenda_m - p.line.gasometro_m + x[2])) <= START_X_TOL_M:
        todo = (f"x is at the other station ({p.line.fazenda_m - p.line.gasometro_m:g} m away): is "
                "x measured from Fazenda? The twin's x is m from Gasometro towards Fazenda")
    else:
        todo = ("check the origin and sign of x (m from Gasometro towards Fazenda), or give "
                "--start S (the field time at which the vehicle is at rest at the twin's start)")
    return (f"the field log does not start where the twin starts: its first sample (field t = "
            f"{t0:g} s) has {got}, the twin starts at rest at {twin}: {todo}")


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
        max_duration_s=MAX_RUN_S,
        start_check=start_check,
        reversed_hint="x runs the other way: is x measured from the other end (Fazenda)?",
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
               pressure=None, params=None, force: bool = False, rename=None) -> dict:
    """Import an Aeromovel data-logger CSV (the columns above) to a bag under ``prefix``.

    Columns that are not Aeromovel signals are skipped and listed in the result's ``ignored``.
    ``units`` ({column: unit} or a YAML file; default the CSV's ``.units.yaml`` sidecar),
    ``time_base`` (auto, relative, epoch, offset), ``pressure`` (None: detect, 'gauge',
    'absolute'): ``twin_runtime.field.importer.import_csv``; ``params``: the AeromovelParams whose
    p_atm converts gauge pressures and whose limits check the commands and the run's plausibility
    (:func:`plausibility`; default: the shipped set); ``force``: import an implausible run as it
    is (its problems in the result's ``warnings``); ``rename`` {twin's column: the logger's}
    (``--columns x=pos_mm``): the logger's header renamed first.
    Raises ``twin_runtime.field.importer.FieldError`` (one line) for a bad file.
    """
    from twin_runtime.field.importer import FieldError, import_csv as _import
    from aeromovel_twin.model.params import AeromovelParams
    p = params if params is not None else AeromovelParams()
    header = _header(csv_path, rename)
    mapping, unknown = columns_for(header)
    if not mapping:
        raise FieldError(f"{csv_path}: no Aeromovel column (expected t_s and any of "
                         f"{', '.join(COLUMNS)}; got {', '.join(header)}): name the logger's "
                         "columns with --columns x=NAME,v=NAME,...")
    types = {c: "string" if t == T.COMMANDS["ppu_mode"] else "float" for c, t in mapping.items()}
    res = _import(csv_path, bag_dir, mapping, prefix, types=types, quantities=QUANTITIES,
                  units=units, time_base=time_base, pressure=pressure,
                  atmospheric_pa=p.gas.atmospheric_pressure_pa, command_rules=command_rules(p),
                  plausibility=plausibility(p), force=force, rename=rename)
    res["ignored"] = unknown
    return res


def _header(csv_path, rename=None):
    from twin_runtime.field.importer import _read_lines
    return _read_lines(str(csv_path), "t_s", rename=rename)[1]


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
