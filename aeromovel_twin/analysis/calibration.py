"""Aeromovel calibration on a field run (``pneumatic-twins calibrate``): the generic least squares of
``twin_runtime.field.calibrate`` with the Aeromovel signals and sensor noise.

Fitted signals and their weights 1/sigma (from the resolved ``aeromovel_sensors`` parameters):

* ``x`` position: the encoder counts pulses of ``pulse_resolution_m`` (3.2 cm) and rounds, so the
  field position's error is uniform over one pulse: sigma_x = pulse / sqrt(12) (9.24 mm);
* ``p1al``, ``p2al`` chamber pressures: white noise ``pressure_noise_std_pa`` (30 Pa); a noise-free
  log (0 Pa) is weighted as 1 Pa.

``v`` and ``a`` are left out by default: the line derives them from the same encoder pulses
(counts over 0.2 s, differences), so they add no information and their quantisation steps
(0.16 m/s) make the cost piecewise constant in the parameters. The twin side is its true value
(``/aeromovel/vehicle/position``, ``/aeromovel/chamber*/pressure``) as the sensors read it on
average (``aeromovel_twin.model.sensors.mean_reading``: the pressure offsets added, the position
scaled by ``encoder_scale``): a smooth function of the parameters, the field side carries the
noise. So the sensors' ``p1al_offset_pa``, ``p2al_offset_pa`` and ``encoder_scale`` are fittable
like any float parameter (:class:`SensorReadings`; they cost no twin run) although the sensors
node is not in the fit's runs.

The position's errors are the encoder's rounding at an unknown phase of its pulse grid: their
covariance over the phase is known (``phase_error_covariance``) and gives the position's share of
the intervals (:meth:`SensorReadings.error_covariance`).

The seal table (``seal_table``, ``--fit-seal-table N``): N knots evenly spaced over the field run's
travel (its measured positions' range), their friction (and/or leak) factors fitted, started at
the table in force at the knots, with the second differences over ``SEAL_SMOOTHING_SD`` as extra
residuals (docs/replay.md, "Fitting the seal table").
"""
from __future__ import annotations

import math

import numpy as np

from aeromovel_twin.analysis import compare

__all__ = ["noise_sigmas", "calibrate", "FIT_SIGNALS", "WHITE_SIGNALS", "QUANTISED_SIGNALS",
           "SENSORS_NODE", "SensorReadings", "seal_table", "SEAL_SMOOTHING_SD", "SEAL_KEYS"]

SENSORS_NODE = "aeromovel_sensors"
FIT_SIGNALS = ("x", "p1al", "p2al")
#: the signals whose sensor noise is white (their residuals at the right parameters are white and
#: are tested, Ljung-Box); x is the encoder's rounding: constant while the vehicle stands, so its
#: residuals are correlated whatever the parameters (its RMS is tested, not its whiteness)
WHITE_SIGNALS = ("p1al", "p2al")
#: the encoder's signal: a reading repeated while the vehicle stands is one reading (its rounding
#: error is the same in each repeat), weighted so (twin_runtime.field.calibrate.run_weights)
QUANTISED_SIGNALS = ("x",)
#: the weight floor of a noise-free pressure log [Pa]
MIN_PRESSURE_SIGMA_PA = 1.0
PLANT_NODE = "aeromovel_plant"
#: the seal table's parameters (``line.*`` of the plant): positions and the two factor tables
SEAL_KEYS = {"positions": f"{PLANT_NODE}.line.seal_positions_m",
             "friction": f"{PLANT_NODE}.line.seal_friction_factor",
             "leak": f"{PLANT_NODE}.line.seal_leak_factor"}
#: the prior standard deviation of a second difference of the fitted seal factors [-]
SEAL_SMOOTHING_SD = 0.1


class SensorReadings:
    """The ``observation`` of ``twin_runtime.field.calibrate.calibrate``: what the Aeromovel
    sensors read of the twin's true values (their offsets and encoder scale), and the encoder's
    error covariance. Module-level and stateless: it travels to the engine's workers."""

    nodes = (SENSORS_NODE,)
    #: the parameters that act on the readings (``model.sensors.READING_CHANNELS``)
    fittable = ("p1al_offset_pa", "p2al_offset_pa", "ppu_offset_pa", "encoder_scale",
                "encoder_phase")

    @staticmethod
    def values(get) -> dict:
        from aeromovel_twin.model.sensors import READING_CHANNELS
        keys = set(READING_CHANNELS.values()) | {"pulse_resolution_m", "encoder_phase"}
        return {f"{SENSORS_NODE}.{k}": float(get(SENSORS_NODE, k)) for k in sorted(keys)}

    @staticmethod
    def read(name, y, values):
        from aeromovel_twin.model.sensors import READING_CHANNELS, mean_reading
        if name not in READING_CHANNELS:
            return y
        y = np.asarray(y, float)
        return mean_reading(name, y, float(y[0]) if y.size else 0.0,
                            lambda k: values[f"{SENSORS_NODE}.{k}"])

    @staticmethod
    def error_covariance(name, y, y0, values):
        """The position's: the rounding errors' covariance over a uniform phase, res^2 (min(f_j,
        f_k) - f_j f_k) at u = s (x - x_0) / res pulses (the reading without the phase's mean
        shift); None for the other signals."""
        if name != "x":
            return None
        from aeromovel_twin.model.sensors import phase_error_covariance
        res = values[f"{SENSORS_NODE}.pulse_resolution_m"]
        y = np.asarray(y, float)
        shift = values[f"{SENSORS_NODE}.encoder_phase"] - 0.5     # mean_reading's, taken out
        d = y - y0 - shift * res * np.minimum(1.0, np.abs(y - y0) / res)
        return res ** 2 * phase_error_covariance(d / res)


def seal_table(n_knots, field_bag, params_files=(), sets=(), graph="aeromovel",
               factors=("friction",), smoothing_sd=SEAL_SMOOTHING_SD):
    """(sets, fit keys, smooth) of a seal table fit: ``n_knots`` evenly spaced positions over the
    field run's measured travel, the ``factors`` (``friction``, ``leak``) of each knot fitted and
    started at the table in force there (``model.seals.seal_factor``), the other factor held at
    it; ``smooth`` for ``twin_runtime.field.calibrate.calibrate``. CalibrationError (one line)
    for a bad request."""
    from twin_runtime.backends.local import NULL_STREAM
    from twin_runtime.bag.reader import read_topics
    from twin_runtime.field.calibrate import CalibrationError
    from twin_runtime.field.importer import field_topic
    from twin_runtime.graph import build_local
    from twin_runtime.sweep.spec import format_set
    from aeromovel_twin import topics as T
    from aeromovel_twin.model.params import SEAL_TABLE_MAX
    from aeromovel_twin.model.seals import seal_factor
    if isinstance(n_knots, bool) or not isinstance(n_knots, int) or not 3 <= n_knots <= SEAL_TABLE_MAX:
        raise CalibrationError(f"--fit-seal-table {n_knots!r}: accepted an integer 3 .. "
                               f"{SEAL_TABLE_MAX} (knots; 3 or more for the smoothing)")
    bad = [f for f in factors if f not in ("friction", "leak")]
    if bad or not factors:
        raise CalibrationError(f"--seal-factors {' '.join(factors)}: accepted friction, leak")
    spec = compare.replay_spec()
    topic = field_topic(T.MEASURED_POSITION, spec.prefix)
    data = read_topics(field_bag, [topic], 0)
    x = np.asarray(data[topic][1], float) if topic in data else np.zeros(0)
    x = x[np.isfinite(x)]
    if x.size < 2 or not np.ptp(x) > 1.0:
        raise CalibrationError(f"--fit-seal-table: {field_bag} has no measured travel (x) to "
                               "place the knots on")
    built = build_local(graph, params_files=params_files, sets=sets, log_stream=NULL_STREAM,
                        log_level="FATAL", with_summary=False)
    plant = built.graph.nodes[PLANT_NODE]
    table = {k: [float(v) for v in plant.get_parameter(key.split(".", 1)[1]).value]
             for k, key in SEAL_KEYS.items()}
    knots = np.linspace(float(x.min()), float(x.max()), n_knots)
    xs = table["positions"]
    out_sets = [format_set(SEAL_KEYS["positions"], [float(v) for v in knots])]
    keys, smooth = [], []
    for which in ("friction", "leak"):
        vals = [float(seal_factor(float(k), len(xs), xs, table[which])) for k in knots]
        out_sets.append(format_set(SEAL_KEYS[which], vals))
        if which in factors:
            ks = [f"{SEAL_KEYS[which]}[{i}]" for i in range(n_knots)]
            keys += ks
            smooth.append((ks, float(smoothing_sd)))
    return out_sets, keys, smooth


def noise_sigmas(get) -> dict:
    """{signal: sigma} from the twin's resolved sensor parameters (``get(node, key)``)."""
    pulse = float(get(SENSORS_NODE, "pulse_resolution_m"))
    sp = max(float(get(SENSORS_NODE, "pressure_noise_std_pa")), MIN_PRESSURE_SIGMA_PA)
    return {"x": pulse / math.sqrt(12.0), "p1al": sp, "p2al": sp}


def calibrate(field_bag, out_dir, fit_keys, params_files=(), sets=(), graph="aeromovel", **kw):
    """Calibrate ``fit_keys`` (``node.key`` as in ``--set``) of the Aeromovel twin on a field bag
    (``/field/aeromovel/...``); ``kw`` as ``twin_runtime.field.calibrate.calibrate`` (``start_s``,
    ``duration_s``, ``workers``, ``fit_signals``, ``diff_step``, ``max_iterations``, ``plots``,
    ``progress``). Returns the report (also ``out_dir/calibration.json``)."""
    from twin_runtime.field.calibrate import calibrate as _calibrate
    table = kw.pop("seal_table", None)
    if table:
        t_sets, t_keys, t_smooth = seal_table(int(table), field_bag, params_files, sets, graph,
                                              factors=tuple(kw.pop("seal_factors", ("friction",))),
                                              smoothing_sd=kw.pop("seal_smoothing_sd",
                                                                  SEAL_SMOOTHING_SD))
        sets = list(sets) + t_sets
        fit_keys = list(fit_keys) + t_keys
        kw["smooth"] = list(kw.get("smooth", ())) + t_smooth
        kw["output_sets"] = list(kw.get("output_sets", ())) + t_sets   # the knots, in the yaml
    else:
        kw.pop("seal_factors", None)
        kw.pop("seal_smoothing_sd", None)
    kw.setdefault("observation", SensorReadings())
    kw.setdefault("fit_signals", FIT_SIGNALS)
    kw.setdefault("white_signals", WHITE_SIGNALS)
    kw.setdefault("quantised_signals", QUANTISED_SIGNALS)
    kw.setdefault("drop_nodes", (SENSORS_NODE,))   # the fit compares true values
    return _calibrate(graph, field_bag, out_dir, fit_keys, params_files, sets,
                      spec=compare.replay_spec(), sigmas=noise_sigmas, **kw)
