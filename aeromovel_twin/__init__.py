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
                   "command_timeout_s", "safe_brake_pressure_pa", "safe_vent_speed_mps")


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'aeromovel_twin' has no attribute {name!r}")


def load_params(*paths):
    """AeromovelParams from ROS 2 params YAML files (the ``aeromovel_plant`` and ``/**`` sections,
    later files winning), read as ``pneumatic-twins run`` reads them.

    Raises ValueError with a one-line message for a missing file or a bad value.
    """
    from twin_runtime.params import ParameterError as FileError, node_section
    from aeromovel_twin.model.params import AeromovelParams, ParameterError
    try:
        model = node_section(paths, PLANT_NODE, exclude=_NODE_ONLY_KEYS)
    except FileError as e:
        raise ValueError(e.line()) from None
    try:
        return AeromovelParams.from_dict(model)
    except ParameterError as e:
        raise ValueError(f"error: {', '.join(map(str, paths))}: node '{PLANT_NODE}': key '{e.key}' = "
                         f"{e.value!r}: accepted {e.accepted}") from None


__all__ = ["load_params", *_API]
