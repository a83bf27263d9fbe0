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
(``/aeromovel/vehicle/position``, ``/aeromovel/chamber*/pressure``): a smooth function of the
parameters, the field side carries the noise.
"""
from __future__ import annotations

import math

from aeromovel_twin.analysis import compare

__all__ = ["noise_sigmas", "calibrate", "FIT_SIGNALS", "WHITE_SIGNALS", "QUANTISED_SIGNALS", "SENSORS_NODE"]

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
    kw.setdefault("fit_signals", FIT_SIGNALS)
    kw.setdefault("white_signals", WHITE_SIGNALS)
    kw.setdefault("quantised_signals", QUANTISED_SIGNALS)
    kw.setdefault("drop_nodes", (SENSORS_NODE,))   # the fit compares true values
    return _calibrate(graph, field_bag, out_dir, fit_keys, params_files, sets,
                      spec=compare.replay_spec(), sigmas=noise_sigmas, **kw)
