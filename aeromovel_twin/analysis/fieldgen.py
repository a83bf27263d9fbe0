"""Aeromovel field data made by the twin (``pneumatic-twins field generate``): a "real line" with
hidden parameters, measured by the twin's sensor chain, written as the line's data logger would.

    from aeromovel_twin.analysis import fieldgen
    fieldgen.generate("run.csv", sets=["aeromovel_plant.vehicle.mass_kg=12560.3"], seed=3,
                      clock_offset_s=3.7)

The run is the graph ``aeromovel`` (plant, sensors, trip sequencer: the paper's round trip) with
the ``--set``/``--params`` given. Logged (``aeromovel_twin.analysis.compare`` columns):

* measured ``x``, ``v``, ``a``, ``p1al``, ``p2al`` (``/aeromovel/measured/...``: 3.2 cm encoder,
  0.2 s speed window, 30 Pa pressure noise with the sensors' ``seed``) at ``rate_hz`` (10 Hz);
  the encoder's pulse grid starts at a random phase drawn from the seed
  (``aeromovel_sensors.encoder_random_phase = 1``; ``random_phase=False``: the twin's fixed
  half-pulse), as a real start position lies anywhere between two magnets; the sensors' offsets
  and encoder scale are ``--set``s like any hidden value
  (``aeromovel_sensors.p1al_offset_pa=800.0``, ``aeromovel_sensors.encoder_scale=1.01``);
* the sequencer's commands ``vp1 ... brake_pressure_pa`` when they change.

``clock_offset_s`` = S: the logger ran S seconds before the sequencer's first command; its first S
seconds are the line at rest (x = the twin's first measured position, v = a = 0, both pressures
atmospheric + the sensors' offsets and noise), no command logged; everything after is the twin's run shifted by S.
``gauge``: pressures written gauge (absolute - the gas's ``atmospheric_pressure_pa``), else absolute.
``noise=False``: ``aeromovel_sensors.pressure_noise_std_pa = 0`` (the encoder's 3.2 cm quantisation
is the sensor's resolution and stays).
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from aeromovel_twin.analysis import compare

__all__ = ["generate", "EXAMPLE_HIDDEN", "SENSORS_NODE", "PLANT_NODE"]

SENSORS_NODE = "aeromovel_sensors"
PLANT_NODE = "aeromovel_plant"

#: the hidden parameters of ``examples/run.csv``: mass +8 %, piston leakage area x2, propulsion
#: valve coefficient -10 % (config/porto_alegre.yaml nominal: 10922 kg, 0.005 m^2, 0.93 kg/(s
#: Pa^0.5)); issue 9's mass +15 % overshoots the Gasometro station into its buffer (3.4 m/s) on
#: the open-loop return; of +5, +8, +10, +12.6 % tried, +8 % is the largest that stops short of
#: it (the vehicle 0.6 m before the buffer face)
EXAMPLE_HIDDEN = {
    "aeromovel_plant.vehicle.mass_kg": 11795.8,
    "aeromovel_plant.leakage.piston_leak_area_m2": 2.0 * 0.005,
    "aeromovel_plant.valves.vp_k_qm": 0.9 * 0.93,
}


def generate(out_csv, *, sets: Sequence[str] = (), params_files: Sequence[str] = (),
             seed: int = 1, gauge: bool = False, clock_offset_s: float = 0.0, noise: bool = True,
             duration_s: Optional[float] = None, rate_hz: float = 10.0, commands: bool = True,
             graph: str = "aeromovel", random_phase: bool = True) -> dict:
    """Run the twin with ``sets`` (the hidden parameters) and write the logger CSV ``out_csv``.

    Returns the ``twin_runtime.field.generate.write_log`` result plus ``hidden`` (the ``--set``s),
    ``seed``, ``gauge``, ``noise``, ``random_phase``, ``encoder_phase`` (phi of the pulse grid
    [pulses]: the position's rounding error lies in [(phi - 1) res, phi res]), ``p_atm_pa``,
    ``pressure_noise_std_pa``, ``duration_s``.
    Raises ``twin_runtime.params.ParameterError`` for a bad parameter, ``GeneratorError`` for a bad
    offset or rate.
    """
    from twin_runtime.field.generate import GeneratorError, collect_run, write_log
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise GeneratorError(f"seed {seed!r}: accepted an integer >= 0")
    run_sets = [f"{SENSORS_NODE}.seed={seed}",
                f"{SENSORS_NODE}.encoder_random_phase={1 if random_phase else 0}"]
    if not noise:
        run_sets.append(f"{SENSORS_NODE}.pressure_noise_std_pa=0.0")
    run_sets += list(sets)
    cols = dict(compare.MEASURED_COLUMNS)
    if commands:
        cols.update(compare.COMMAND_COLUMNS)
    by_topic = {t: c for c, t in cols.items()}
    built, data = collect_run(graph, list(by_topic), params_files=params_files, sets=run_sets,
                              duration_s=duration_s)
    g = built.graph
    p_atm = float(g._node_named(PLANT_NODE).get_parameter("gas.atmospheric_pressure_pa").value)
    sensors = g._node_named(SENSORS_NODE)
    sigma = float(sensors.get_parameter("pressure_noise_std_pa").value)
    off1, off2 = (float(sensors.get_parameter(k).value) for k in ("p1al_offset_pa",
                                                                   "p2al_offset_pa"))
    series = {by_topic[t]: v for t, v in data.items()}
    x0 = float(series["x"][1][0]) if "x" in series else 0.0
    rng = np.random.default_rng([int(seed), 9])    # the rest period's own noise stream

    def rest_row(_t):
        return {"x": x0, "v": 0.0, "a": 0.0,
                "p1al": p_atm + off1 + sigma * rng.standard_normal(),
                "p2al": p_atm + off2 + sigma * rng.standard_normal()}

    transform = {c: (lambda v: v - p_atm) for c in ("p1al", "p2al")} if gauge else {}
    hidden = list(sets)
    comments = [
        "Aeromovel field data generated by the twin (pneumatic-twins field generate): "
        "NOT a measurement",
        "hidden parameters: " + (", ".join(hidden) if hidden else "none (the nominal twin)")
        + f"; sensors seed {seed}; pressure noise {sigma:g} Pa (1 sigma); encoder phase "
        + ("random (seeded)" if random_phase else "0.5 pulse"),
        f"logger clock: started {float(clock_offset_s):g} s before the twin's t = 0 (the "
        "controller's start; its first command one tick later); "
        f"measured columns at {rate_hz:g} Hz, commands on change",
        "pressures " + (f"GAUGE (absolute - {p_atm:g} Pa)" if gauge else "absolute [Pa]")
        + "; SI units (docs/replay.md, 'The CSV format')",
    ]
    res = write_log(out_csv, series, measured=list(compare.MEASURED_COLUMNS),
                    commands=list(compare.COMMAND_COLUMNS) if commands else [],
                    clock_offset_s=clock_offset_s, rate_hz=rate_hz, rest_row=rest_row,
                    transform=transform, comments=comments)
    from aeromovel_twin.model.sensors import SensorParams, encoder_phase
    phase = encoder_phase(SensorParams.from_dict(
        {k: sensors.get_parameter(k).value for k in ("seed", "encoder_phase",
                                                     "encoder_random_phase")}))
    res.update({"hidden": hidden, "seed": seed, "gauge": bool(gauge), "noise": bool(noise),
                "random_phase": bool(random_phase), "encoder_phase": phase,
                "p_atm_pa": p_atm, "pressure_noise_std_pa": sigma,
                "duration_s": g.now_ns / 1e9})
    return res
