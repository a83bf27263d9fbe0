"""Aeromovel twin of the Porto Alegre test line (paper 001).

Notebook API::

    import aeromovel_twin as am
    p = am.load_params("config/porto_alegre.yaml")    # or am.AeromovelParams() (the same set)
    trip = am.simulate_trip(p)                         # the paper's round trip, plant + sequencer
    trip["events"], trip["legs"], trip["t"], trip["outputs"]["speed_mps"]
    sim = am.PlantSimulator(p)                         # or drive the plant yourself:
    sim.advance(1.0, am.Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0))

The model is in aeromovel_twin.model (one module per subsystem), the trip procedure in
aeromovel_twin.control; decisions about the paper in docs/model-notes.md.
"""
import importlib

#: public name -> module that defines it (imported on first use)
_API = {
    "AeromovelParams": "aeromovel_twin.model.params", "ParameterError": "aeromovel_twin.model.params",
    "Inputs": "aeromovel_twin.model.plant", "rhs": "aeromovel_twin.model.plant",
    "outputs": "aeromovel_twin.model.plant", "STATE_NAMES": "aeromovel_twin.model.plant",
    "PlantSimulator": "aeromovel_twin.model.simulator",
    "TripSequencer": "aeromovel_twin.control.trip_sequencer",
    "TripSequencerParams": "aeromovel_twin.control.trip_sequencer",
    "simulate_trip": "aeromovel_twin.analysis.trip", "replay_timeline": "aeromovel_twin.analysis.trip",
}

PLANT_NODE = "aeromovel_plant"
#: keys of the plant node that are not model parameters (declared by the node itself)
#: (and the command watchdog's, aeromovel_twin.model.watchdog.WatchdogParams)
_NODE_ONLY_KEYS = ("tick_s", "aux_publish_period_s", "real_time_factor", "use_sim_time",
                   "command_timeout_s", "safe_brake_pressure_pa", "safe_vent_speed_mps",
                   "emergency_vent_speed_mps", "emergency_reset_speed_mps")


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'aeromovel_twin' has no attribute {name!r}")


SEQUENCER_NODE = "aeromovel_trip_sequencer"
#: sequencer node keys that are no procedure parameters (the node's own; tick_s is used: the trip's tick)
_SEQUENCER_NODE_KEYS = ("tick_s", "republish_period_s", "mode", "closed_loop", "line", "use_sim_time")


def _graph_nodes():
    """The node names of the shipped Aeromovel graphs (open and closed loop)."""
    from twin_runtime.graph import load_graph
    return {n.name for g in ("aeromovel", "aeromovel_closed_loop") for n in load_graph(g).nodes}


def load_params(*paths, warn: bool = True):
    """The parameters of a trip from ROS 2 params YAML files, read as ``pneumatic-twins run`` reads
    them (every node section and ``/**``, later files winning): a ``TripParams``
    (``aeromovel_twin.analysis.trip``), which is the plant's AeromovelParams (``aeromovel_plant``
    and ``/**``) carrying the ``aeromovel_trip_sequencer`` section (``.trip_sequencer``, on the
    file's line) and its ``tick_s``; ``simulate_trip(load_params(f))`` is the CLI's trip for ``f``.

    Keys that neither the plant model nor the sequencer takes (the plant node's own keys such as
    ``command_timeout_s``, the sensors' section, other nodes) are listed in ``.ignored``
    (``node.key``); they are the other nodes' (a shipped file loads silently). With ``warn``, the
    keys of a section that no node of the Aeromovel graphs reads (``aeromovel_plnat``: a node
    name mistyped) are said in one ``IgnoredParametersWarning``. Raises ValueError with a one-line
    message for a missing file or a bad value.
    """
    import warnings

    from twin_spec import IgnoredParametersWarning

    from twin_runtime.params import ParameterError, flatten, node_section, other_node_keys
    from aeromovel_twin.analysis.trip import TripParams
    from aeromovel_twin.control.trip_sequencer import TripSequencerParams
    from aeromovel_twin.model.params import AeromovelParams, LineParams
    where = ", ".join(map(str, paths))
    try:
        model = node_section(paths, PLANT_NODE, exclude=_NODE_ONLY_KEYS)
        plant_all = node_section(paths, PLANT_NODE)
        seq_all = node_section(paths, SEQUENCER_NODE)
        others = other_node_keys(paths, (PLANT_NODE, SEQUENCER_NODE))
    except ParameterError as e:
        raise ValueError(e.line()) from None
    node = PLANT_NODE
    try:
        plant = AeromovelParams.from_dict(model)
        node = SEQUENCER_NODE
        seq_line = LineParams.from_dict(seq_all.get("line") or {})
        seq_values = {k: v for k, v in seq_all.items() if k not in _SEQUENCER_NODE_KEYS}
        seq = TripSequencerParams.from_line(seq_line, seq_values)
    except ParameterError as e:
        raise ValueError(f"error: {where}: node '{node}': key '{e.key}' = {e.value!r}: accepted "
                         f"{e.accepted}") from None
    tick = seq_all.get("tick_s")
    ignored = [f"{PLANT_NODE}.{k}" for k in sorted(flatten({k: v for k, v in plant_all.items()
                                                            if k in _NODE_ONLY_KEYS}))]
    ignored += [f"{SEQUENCER_NODE}.{k}" for k in sorted(flatten(
        {k: v for k, v in seq_all.items() if k in _SEQUENCER_NODE_KEYS and k not in
         ("tick_s", "line")}))]
    ignored += others
    strays = [k for k in others if k.split(".", 1)[0] not in _graph_nodes()]
    if warn and strays:
        warnings.warn(f"load_params({where}): ignored {len(strays)} key(s) of node sections that no "
                      f"node of the Aeromovel graphs reads (a node name mistyped?): "
                      f"{', '.join(strays)}", IgnoredParametersWarning, stacklevel=2)
    return TripParams(**{n: getattr(plant, n) for n in plant.to_dict()}, trip_sequencer=seq,
                      tick_s=float(tick) if tick is not None else None, ignored=tuple(ignored),
                      files=tuple(map(str, paths)))


__all__ = ["load_params", *_API]
