"""Measurement model of the Porto Alegre test line (paper 001, section 5).

What the real line measures, as the paper describes it:

* **Speed** from magnetic-pulse sensors with an input resolution of 3.2 cm that "operate in the same
  way as an optical incremental encoder". Here: a (quadrature) incremental encoder whose count n is the
  true displacement from the start position divided by the pulse pitch ``pulse_resolution_m`` (res),
  rounded to the nearest pulse (the half-pulse phase offset keeps a vehicle at rest on a stable
  count). It is read every ``sample_period_s`` (T, the acquisition period, 0.05 s = the controller
  tick). The published speed is the number of pulses counted over the last ``speed_window_s``
  (W = m T, a whole number of samples, 0.2 s) times the pitch divided by the window,
  ``v_k = (n_k - n_{k-m}) * res / W``: the mean speed over the window (it lags the true speed by W/2;
  its quantum is res / W = 0.16 m/s). Speed is signed (the count follows the direction); the plots
  invert the sign on the return trip as the paper does.
* **Position** "estimated by integrating the signal from the velocity sensors" with the forward
  finite-difference (explicit Euler) rule over the raw per-sample pulse rate,
  ``x_k = x_{k-1} + T * (n_k - n_{k-1}) * res / T``. Started from the known station position x_0
  this is exactly ``x_0 + n_k * res``: the position is quantised in 3.2 cm steps, without lag.
* **Acceleration** "through numerical differentiation of the measured velocity" by the forward
  difference over one window, ``a_{k-m} = (v_k - v_{k-m}) / W``; it can only be computed once v_k
  is known, so the value published at sample k is ``a_{k-m}`` (it lags the true acceleration by W;
  quantum res / W^2 = 0.8 m/s^2; 0 until two windows have been counted). With W = T this is the
  plain ``(v_k - v_{k-1}) / T``.
* **Chamber pressures** p1al and p2al from membrane sensors on the piston faces: an optional
  first-order lag (time constant ``pressure_lag_s``, 0 = none; exact exponential update between
  observations), a zero offset (``p1al_offset_pa``, ``p2al_offset_pa``: the reading at a true
  pressure p is p + offset, a transmitter's zero error; 0 by default) plus white Gaussian noise of
  standard deviation ``pressure_noise_std_pa`` drawn from a seeded ``numpy.random.Generator`` so
  that runs are deterministic.

* **Encoder errors** (ours: the paper gives only the 3.2 cm resolution). The pulses are counted on
  the real wheel and converted to distance with the nominal pitch: the pitch on the rail is
  res / s, so the count is ``n = floor(s (x - x_0) / res + phi)`` and the measured displacement
  ``n res`` is s times the true one to within one pulse. ``encoder_scale`` s = measured distance /
  true distance = nominal wheel radius / real wheel radius (s > 1: a worn wheel, smaller than its
  nominal radius, reads long; s < 1: a wheel larger than nominal reads short); 1 by default.
  ``phi`` is the phase of the pulse grid at the start position, in pulses: ``encoder_phase`` (0.5 by
  default: the nearest pulse, the half-pulse offset above), or with ``encoder_random_phase`` = 1 a
  uniform draw in [0, 1) from a third generator seeded with (``seed``, 2) (the start position is
  anywhere between two magnets). For phi fixed the rounding error e = n res - (x - x_0) is a
  deterministic saw-tooth of the displacement; over random phases it is, at a displacement of
  u = (x - x_0) / res pulses with fractional part f, -f res with probability 1 - f and
  (1 - f) res with probability f: mean 0, variance f (1 - f) res^2, and the errors at two
  displacements have the covariance (min(f_j, f_k) - f_j f_k) res^2
  (:func:`phase_error_covariance`).

* **PPU distribution pressure** p_0-1 (eq. 17, between the PPU's valves 2, 4 and Vp1: what a
  controller reads to know the pressure it is about to let into the pipe): a pressure transmitter of
  the same kind, with its own first-order lag ``ppu_pressure_lag_s`` and white noise
  ``ppu_pressure_noise_std_pa`` and zero offset ``ppu_offset_pa``, drawn from a second generator
  seeded with (``seed``, 1), so that the chamber channels' noise is the same with or without it.

* **Wheel speeds** (one per truck, ``PhonicWheelSensor``): a phonic (tone) wheel of ``teeth`` teeth
  on one axle of each truck, read by an active (Hall) sensor with direction detection. The
  electronics time-stamp every tooth edge with a free-running timer of ``timer_resolution_s``
  (plus a Gaussian jitter ``edge_jitter_std_s``, seeded), and at every sample publish
  ``(n - 1) * (2 pi / teeth) / (t_last_edge - t_first_edge)`` over the n >= 2 edges of the last
  sample period (edge counting with period timing, the usual ABS wheel-speed method). With fewer
  than two edges in the period it uses the last two edges seen, but never more than
  ``pitch / (t - t_last_edge)`` (the wheel cannot be faster than that without having shown an
  edge); with no edge for ``timeout_s`` it reads 0 (a wheel slower than ``pitch / timeout_s``,
  0.126 rad/s = 3 cm/s at the rim with the defaults, reads as stopped). Resolution: at the default
  100 teeth and 1 us timer, 48 rad/s (12 m/s) gives ~38 edges per 0.05 s, a timing quantum of
  ~2e-5 relative (0.001 rad/s) and a jitter error of ~1e-3 rad/s (1 sigma, 10 us); below ~0.6 rad/s
  (fewer than one edge per period) the reading lags by up to one tooth period.

Pure: no ROS, no files. The node (``aeromovel_twin.nodes.sensors``) feeds the true signals with
``observe_position`` / ``observe_pressures`` as they arrive and calls ``sample`` on its timer.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin_spec import Section, cross_field_error, param

from .params import ParameterError

__all__ = ["SensorParams", "Measurement", "AeromovelSensors", "measure_arrays", "ParameterError",
           "WheelSensorParams", "PhonicWheelSensor", "mean_reading", "phase_error_covariance",
           "encoder_phase",
           "READING_CHANNELS", "BaliseParams", "BaliseReader"]


@dataclass(frozen=True)
class SensorParams(Section):
    """Parameters of the measurement chain (section 5 of the paper; values it does not give are ours).

    sample_period_s: sample period T of the acquisition [s] (ours: 0.05 s, the controller tick).
    speed_window_s: window W over which pulses are counted for the speed, a whole multiple of T [s]
        (ours: 0.2 s).
    pulse_resolution_m: distance between two magnetic pulses [m] (paper: 3.2 cm).
    pressure_noise_std_pa: standard deviation of the membrane sensors' white noise [Pa] (ours: 30 Pa).
    pressure_lag_s: time constant of the membrane sensors' first-order lag [s]; 0 = no lag (ours: 0).
    ppu_pressure_noise_std_pa: the PPU distribution pressure transmitter's white noise [Pa] (ours:
        30 Pa, a 0.1 % class transmitter of a 0-30 kPa range).
    ppu_pressure_lag_s: its first-order lag [s]; 0 = none (ours: 0.05 s, a transmitter's damping).
    seed: seed of the noise generator [-] (integer >= 0).
    p1al_offset_pa, p2al_offset_pa, ppu_offset_pa: zero offsets of the chamber sensors and of the
        PPU transmitter [Pa]: the reading is the true pressure + the offset (ours: 0).
    encoder_scale: s, measured distance / true distance of the encoder = nominal wheel radius /
        real wheel radius [-] (s > 1: the wheel is smaller than nominal, the encoder reads long;
        ours: 1).
    encoder_phase: phase of the pulse grid at the start position, in pulses [0, 1) (0.5: the
        nearest pulse; ours: 0.5).
    encoder_random_phase: 1 = the phase is a seeded uniform draw in [0, 1) instead of
        ``encoder_phase`` (0/1; ours: 0).
    """

    sample_period_s: float = param(0.05, 0.0, 10.0, unit="s")
    speed_window_s: float = param(0.2, 0.0, 100.0, unit="s")
    pulse_resolution_m: float = param(0.032, 0.0, 1.0, unit="m")
    pressure_noise_std_pa: float = param(30.0, 0.0, 1e5, lo_open=False, unit="Pa")
    pressure_lag_s: float = param(0.0, 0.0, 100.0, lo_open=False, unit="s")
    ppu_pressure_noise_std_pa: float = param(30.0, 0.0, 1e5, lo_open=False, unit="Pa")
    ppu_pressure_lag_s: float = param(0.05, 0.0, 100.0, lo_open=False, unit="s")
    seed: int = param(0, 0, None, lo_open=False, integer=True)
    p1al_offset_pa: float = param(0.0, -1e5, 1e5, lo_open=False, unit="Pa", typical=(-5e3, 5e3),
                                  description="zero offset of the chamber 1 sensor [Pa]")
    p2al_offset_pa: float = param(0.0, -1e5, 1e5, lo_open=False, unit="Pa", typical=(-5e3, 5e3),
                                  description="zero offset of the chamber 2 sensor [Pa]")
    ppu_offset_pa: float = param(0.0, -1e5, 1e5, lo_open=False, unit="Pa", typical=(-5e3, 5e3),
                                 description="zero offset of the PPU pressure transmitter [Pa]")
    encoder_scale: float = param(1.0, 0.5, 2.0, unit="", typical=(0.9, 1.1),
                                 description="measured / true distance of the encoder (nominal / "
                                             "real wheel radius)")
    encoder_phase: float = param(0.5, 0.0, 1.0, lo_open=False, hi_open=True, unit="pulse",
                                 description="phase of the pulse grid at the start [pulses]")
    encoder_random_phase: int = param(0, 0, 1, lo_open=False, integer=True,
                                      description="1 = a seeded uniform encoder phase")

    def _check(self):
        m = self.speed_window_s / self.sample_period_s
        if not math.isfinite(m) or m < 1.0 - 1e-9 or abs(m - round(m)) > 1e-6:   # inf: T ~ 1e-310 s
            raise cross_field_error(
                "speed_window_s", self.speed_window_s,
                f"a whole multiple of sample_period_s = {self.sample_period_s:g} s",
                "sample_period_s", self.sample_period_s,
                f"a whole fraction of speed_window_s = {self.speed_window_s:g} s")

    @property
    def window_samples(self) -> int:
        """m = W / T, the speed window in samples."""
        return int(round(self.speed_window_s / self.sample_period_s))


class Measurement(NamedTuple):
    """One sample of the measurement chain (immutable; a named tuple: one is made every sample).

    position_m: measured position [m]; speed_mps: measured speed [m/s];
    acceleration_mps2: measured acceleration [m/s^2]; p1al_pa, p2al_pa: measured pressures on the
    piston faces of chambers 1 and 2 [Pa abs] (NaN until a pressure was observed); ppu_pa: the
    measured PPU distribution pressure p_0-1 [Pa abs] (NaN until observed).
    """

    t_s: float
    position_m: float
    speed_mps: float
    acceleration_mps2: float
    p1al_pa: float
    p2al_pa: float
    ppu_pa: float = math.nan


def _window(span_s: float, window_s: float) -> float:
    """The time the last window of samples spans [s]: ``window_s`` when they came every
    sample period (to the rounding of the sums), else their real span: a sampler that missed
    samples (under ROS without lockstep a late sim-time timer skips periods) must not read the
    pulses of a longer time as if they came in one window."""
    return span_s if span_s > 0.0 and abs(span_s - window_s) > 1e-9 * window_s else window_s


class AeromovelSensors:
    """Encoder, speed/position/acceleration estimates and membrane pressure sensors (paper section 5)."""

    def __init__(self, params: SensorParams | None = None, x0_m: float | None = None):
        self.p = params if params is not None else SensorParams()
        self._rng = np.random.default_rng(self.p.seed)
        self._x0 = None if x0_m is None else float(x0_m)   # encoder reference = start position [m]
        self._count = 0            # pulses since the reference (signed)
        m = self.p.window_samples
        self._counts = deque(maxlen=m + 1)    # (t [s], count) at the last m + 1 samples
        self._speeds = deque(maxlen=m + 1)    # (t [s], speed [m/s]) at the last m + 1 samples
        self._pf = [math.nan, math.nan, math.nan]   # lagged pressures (p1al, p2al, p_0-1) [Pa]
        self._tp = [0.0, 0.0, 0.0]        # time of each channel's last observation [s]
        self._tau = (self.p.pressure_lag_s, self.p.pressure_lag_s, self.p.ppu_pressure_lag_s)
        self._rng_ppu = np.random.default_rng([self.p.seed, 1])   # the PPU channel's own stream
        self._noise_ppu = []
        self._noise_ppu_i = 0
        self.samples = 0
        self._noise = []           # pre-drawn noise samples [Pa] and the next index
        self._noise_i = 0
        #: phase phi of the pulse grid at the start [pulses] (its own stream: the pressure noise
        #: is the same whichever phase)
        self.phase = encoder_phase(self.p)
        self._offsets = (self.p.p1al_offset_pa, self.p.p2al_offset_pa, self.p.ppu_offset_pa)

    # -- inputs -----------------------------------------------------------------------------
    def observe_position(self, t_s: float, x_m: float) -> None:
        """The encoder sees the true position x_m [m] at time t_s [s]; non-finite values are ignored."""
        x = float(x_m)
        if not math.isfinite(x):
            return
        if self._x0 is None:
            self._x0 = x
        # incremental encoder: pulses of the real wheel passed since the reference, from the
        # grid's phase (0.5: the nearest pulse); encoder_scale s: the rail pitch is res / s
        self._count = int(math.floor(self.p.encoder_scale * (x - self._x0)
                                     / self.p.pulse_resolution_m + self.phase))

    def observe_pressures(self, t_s: float, p1al_pa: float | None = None,
                          p2al_pa: float | None = None, ppu_pa: float | None = None) -> None:
        """The membranes (and the PPU's transmitter) see the true pressures [Pa abs]; None or
        non-finite leaves a channel as is."""
        for i, v in enumerate((p1al_pa, p2al_pa, ppu_pa)):
            if v is not None:
                self.observe_pressure(i, t_s, v)

    def observe_pressure(self, channel: int, t_s: float, value: float) -> None:
        """One channel of ``observe_pressures`` (0: p1al, 1: p2al, 2: the PPU's p_0-1) sees
        the true pressure ``value`` [Pa abs] at t_s [s]; non-finite leaves it as is."""
        i = channel
        t = float(t_s)
        tau = self._tau[i]
        v = float(value)
        if not math.isfinite(v):
            return
        if not math.isfinite(self._pf[i]):
            self._pf[i] = v        # first observation: the sensor starts settled
        elif tau == 0.0:
            self._pf[i] = v
        else:                      # exact first-order lag over the time since this channel's last input
            dt = max(t - self._tp[i], 0.0)
            self._pf[i] += -math.expm1(-dt / tau) * (v - self._pf[i])
        self._tp[i] = t

    # -- output -----------------------------------------------------------------------------
    def sample(self, t_s: float) -> Measurement:
        """Take one sample at t_s [s] (call once per ``sample_period_s``)."""
        W = self.p.speed_window_s
        res = self.p.pulse_resolution_m
        n = self._count
        counts, speeds = self._counts, self._speeds
        t = float(t_s)
        counts.append((t, n))
        if len(counts) == counts.maxlen:
            t0, n0 = counts[0]
            v = (n - n0) * res / _window(t - t0, W)   # pulses over the last window
            speeds.append((t, v))
        else:
            v = 0.0                                  # the first window is not complete yet
        if len(speeds) == speeds.maxlen:
            t0, v0 = speeds[0]
            a = (v - v0) / _window(t - t0, W)        # forward difference a_{k-m}, published at k
        else:
            a = 0.0
        x = (self._x0 if self._x0 is not None else 0.0) + n * res   # Euler integral from x0
        sd = self.p.pressure_noise_std_pa
        if sd > 0.0:
            if self._noise_i >= len(self._noise):   # draw in blocks: the same stream, fewer calls
                self._noise = (self._rng.standard_normal(512) * sd).tolist()
                self._noise_i = 0
            i = self._noise_i
            e1, e2 = self._noise[i], self._noise[i + 1]
            self._noise_i = i + 2
        else:
            e1 = e2 = 0.0
        off = self._offsets
        p1 = (self._pf[0] + off[0]) + e1      # NaN until the channel was observed
        p2 = (self._pf[1] + off[1]) + e2
        p3 = self._pf[2] + off[2]
        sd = self.p.ppu_pressure_noise_std_pa
        if sd > 0.0 and math.isfinite(p3):
            if self._noise_ppu_i >= len(self._noise_ppu):
                self._noise_ppu = (self._rng_ppu.standard_normal(512) * sd).tolist()
                self._noise_ppu_i = 0
            p3 += self._noise_ppu[self._noise_ppu_i]
            self._noise_ppu_i += 1
        self.samples += 1
        return Measurement(float(t_s), x, v, a, p1, p2, p3)


def encoder_phase(p: SensorParams) -> float:
    """The phase phi of the pulse grid at the start [pulses]: ``encoder_phase``, or with
    ``encoder_random_phase`` the first uniform draw of the generator seeded (``seed``, 2)."""
    if p.encoder_random_phase:
        return float(np.random.default_rng([p.seed, 2]).random())
    return float(p.encoder_phase)


#: the channels of :func:`mean_reading` and the parameter each one's offset / scale is (``x``
#: also reads ``encoder_phase`` and ``pulse_resolution_m``)
READING_CHANNELS = {"x": "encoder_scale", "v": "encoder_scale", "a": "encoder_scale",
                    "p1al": "p1al_offset_pa", "p2al": "p2al_offset_pa", "ppu": "ppu_offset_pa"}


def mean_reading(channel: str, y, x0_m: float, get) -> np.ndarray:
    """The reading of ``channel`` at the true values ``y`` without noise or rounding: what the
    chain above reads on average (over the pressure noise; over the travel for the encoder).

    ``x``: x_0 + s (y - x_0) + (phi - 1/2) res g (``encoder_scale`` s, x_0 the start position [m],
    ``encoder_phase`` phi): over a travel of whole pulses the rounding error floor(u + phi) - u
    averages phi - 1/2 pulses, while at the start (u = 0) the count is exactly 0, so
    g = min(1, |u|) ramps the shift in over the first pulse (u = s (y - x_0) / res); phi = 1/2
    (the default) gives no shift. ``v``, ``a``: s y (counts of the same pulses); ``p1al``,
    ``p2al``, ``ppu``: y + the channel's offset [Pa]. ``get(name)`` -> a ``SensorParams`` value.
    The lags are left out (the calibration compares true values; a lag is a parameter of its
    own)."""
    y = np.asarray(y, dtype=float)
    key = READING_CHANNELS[channel]
    if key == "encoder_scale":
        s = float(get(key))
        if channel != "x":
            return y if s == 1.0 else s * y
        shift = float(get("encoder_phase")) - 0.5
        out = y if s == 1.0 else x0_m + s * (y - x0_m)
        if shift != 0.0:
            res = float(get("pulse_resolution_m"))
            out = out + shift * res * np.minimum(1.0, np.abs(out - x0_m) / res)
        return out
    off = float(get(key))
    return y if off == 0.0 else y + off


def phase_error_covariance(u) -> np.ndarray:
    """Covariance over a uniform encoder phase of the rounding errors [pulses^2] at the
    displacements ``u`` [pulses] (u = s (x - x_0) / res): with f = frac(u), the error at u is
    -f w.p. 1 - f and 1 - f w.p. f, so Cov(e_j, e_k) = min(f_j, f_k) - f_j f_k (module docstring)."""
    f = np.mod(np.asarray(u, dtype=float), 1.0)
    return np.minimum.outer(f, f) - np.outer(f, f)


def measure_arrays(t_s, x_m, p1al_pa, p2al_pa, params: SensorParams | None = None):
    """Apply the measurement chain to sampled true signals (arrays on one time base) [s, m, Pa].

    The true signals are observed at every given time; a sample is taken at every multiple of
    ``sample_period_s`` from t_s[0] (the true value in force at that time). Returns a dict of numpy
    arrays t_s, position_m, speed_mps, acceleration_mps2, p1al_pa, p2al_pa. For tests and notebooks.
    """
    p = params if params is not None else SensorParams()
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x_m, dtype=float)
    q1 = np.asarray(p1al_pa, dtype=float)
    q2 = np.asarray(p2al_pa, dtype=float)
    s = AeromovelSensors(p)
    out = {k: [] for k in ("t_s", "position_m", "speed_mps", "acceleration_mps2", "p1al_pa", "p2al_pa")}
    T = p.sample_period_s
    k_next = 0
    eps = 1e-9 * max(1.0, T)
    for i in range(t.size):
        s.observe_position(t[i], x[i])
        s.observe_pressures(t[i], q1[i], q2[i])
        while t[0] + k_next * T <= t[i] + eps and (i + 1 == t.size or t[0] + k_next * T < t[i + 1] - eps):
            m = s.sample(t[0] + k_next * T)
            for k in out:
                out[k].append(getattr(m, k))
            k_next += 1
    return {k: np.asarray(v) for k, v in out.items()}


@dataclass(frozen=True)
class WheelSensorParams(Section):
    """Phonic-wheel speed sensor, one per truck (ours: the paper has no wheel-speed sensor).

    teeth: teeth of the tone wheel [-]; timer_resolution_s: tick of the edge timer [s];
    edge_jitter_std_s: standard deviation of the edge time-stamp jitter [s] (0 = none);
    timeout_s: no edge for this long reads 0 rad/s [s]; seed: noise seed [-].
    """

    _name = "wheel_sensor"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True,
                         description="1 = publish /aeromovel/measured/wheel_speeds (0/1)")
    teeth: int = param(100, 1, 10000, lo_open=False, integer=True, unit="teeth",
                       description="teeth of the phonic wheel per revolution")
    timer_resolution_s: float = param(1e-6, 0.0, 1e-2, lo_open=False, unit="s",
                                      description="resolution of the edge time stamps [s] (0 = exact)")
    edge_jitter_std_s: float = param(1e-5, 0.0, 1e-2, lo_open=False, unit="s",
                                     description="std of the Gaussian edge-time jitter [s]")
    timeout_s: float = param(0.5, 0.0, 10.0, unit="s",
                             description="no tooth edge for this long reads 0 rad/s [s]")
    seed: int = param(1, 0, 2**31 - 1, lo_open=False, integer=True,
                      description="seed of the jitter generator")


class PhonicWheelSensor:
    """Per-truck tone-wheel sensors: edges from the true wheel angle, speed from edge timing.

    ``observe(t_s, speeds_radps)`` with the true wheel speeds (the plant's
    /aeromovel/wheels/angular_speed, every tick); the angle is integrated with the trapezoidal rule
    between observations and each tooth edge is time-stamped by linear interpolation inside the
    interval, then jittered and quantised to the timer. ``sample(t_s)`` -> list of measured speeds
    [rad/s] (signed: the sensor detects the direction).

    Only the edges the estimate uses are time-stamped (the first and the last of each sample period
    and the one before the last): O(1) per observation whatever the speed; the jitter is drawn in
    seeded blocks.
    """

    def __init__(self, params: WheelSensorParams | None = None, n: int = 2):
        self.p = params if params is not None else WheelSensorParams()
        self.pitch = 2.0 * math.pi / self.p.teeth
        self._rng = np.random.default_rng(self.p.seed)
        self._jit = []
        self._jit_i = 0
        self.n = int(n)
        self._t = None                       # time of the last observation [s]
        self._w = [0.0] * self.n             # last true speeds [rad/s]
        self._theta = [0.0] * self.n         # angle since the start, in pitches [-]
        self._count = [0] * self.n           # edges since the last sample
        self._t_first = [0.0] * self.n       # first edge since the last sample [s]
        self._t_last = [None] * self.n       # last edge [s]
        self._t_prev = [None] * self.n       # the edge before the last [s]
        self._dir = [1] * self.n             # direction of the last edge

    def _stamp(self, te):
        sd = self.p.edge_jitter_std_s
        if sd > 0.0:
            if self._jit_i >= len(self._jit):
                self._jit = (self._rng.standard_normal(256) * sd).tolist()
                self._jit_i = 0
            te += self._jit[self._jit_i]
            self._jit_i += 1
        q = self.p.timer_resolution_s
        if q > 0.0:
            te = math.floor(te / q + 0.5) * q
        return te

    def observe(self, t_s: float, speeds_radps) -> None:
        t = float(t_s)
        if not math.isfinite(t):
            return
        try:
            ws = list(map(float, speeds_radps))
        except (TypeError, ValueError):
            return
        if len(ws) < self.n:
            return
        if self._t is None:
            self._t = t
            self._w = [w if math.isfinite(w) else 0.0 for w in ws[:self.n]]
            return
        dt = t - self._t
        if dt <= 0.0:
            return
        t0 = self._t
        for i in range(self.n):
            w1 = ws[i] if math.isfinite(ws[i]) else self._w[i]
            th0 = self._theta[i]
            th1 = th0 + 0.5 * (self._w[i] + w1) * dt / self.pitch       # trapezoidal angle [pitches]
            k0, k1 = math.floor(th0), math.floor(th1)
            if k1 != k0:
                if k1 > k0:
                    d, first, last = 1, k0 + 1, k1
                else:
                    d, first, last = -1, k0, k1 + 1
                m = abs(k1 - k0)
                span = th1 - th0
                # edge k's time: linear in the angle inside the interval, then stamped
                t_last = self._stamp(t0 + (last - th0) / span * dt)
                if m >= 2:
                    t_prev = self._stamp(t0 + (last - d - th0) / span * dt)
                else:
                    t_prev = self._t_last[i]
                if self._count[i] == 0:
                    self._t_first[i] = (self._stamp(t0 + (first - th0) / span * dt) if m >= 2
                                        else t_last)
                self._count[i] += m
                self._t_prev[i], self._t_last[i] = t_prev, t_last
                self._dir[i] = d
            self._theta[i] = th1
            self._w[i] = w1
        self._t = t

    def sample(self, t_s: float):
        """Measured wheel speeds [rad/s], one per truck."""
        t = float(t_s)
        out = []
        for i in range(self.n):
            w = 0.0
            tl, tp, c = self._t_last[i], self._t_prev[i], self._count[i]
            if c >= 2 and tl > self._t_first[i]:
                w = self._dir[i] * (c - 1) * self.pitch / (tl - self._t_first[i])
            elif tl is not None and tp is not None and t - tl < self.p.timeout_s and tl > tp:
                w = self._dir[i] * self.pitch / (tl - tp)
                bound = self.pitch / max(t - tl, 1e-9)
                if abs(w) > bound:
                    w = math.copysign(bound, w)
            out.append(w if math.isfinite(w) else 0.0)
            self._count[i] = 0
        return out


@dataclass(frozen=True)
class BaliseParams(Section):
    """The balise (transponder) reader on the vehicle (ours: the paper's line has none; issue 22,
    item 3). The balises' positions are the line's ``line.balise_positions_m``."""

    _name = "balise"
    enabled: int = param(0, 0, 1, lo_open=False, integer=True,
                         description="1 = publish /aeromovel/measured/balise at each balise passage (0/1)")
    jitter_std_m: float = param(0.01, 0.0, 1.0, lo_open=False, unit="m",
                                description="standard deviation of the detection position about the "
                                            "balise, one draw per passage [m]")


class BaliseReader:
    """Detects the passages of the vehicle over the balises at ``positions_m`` [m].

    ``step(x_prev, x_now, enc_prev, enc_now)`` once per sample with the TRUE position at the last
    and at this sample [m] and the encoder's measured position at both [m]: when the true position
    has crossed the detection point of a balise (the balise's position plus a Gaussian jitter of
    ``jitter_std_m``, drawn per passage from a generator seeded with (``seed``, 3), so that the
    other channels' streams are unchanged) it returns the telegram
    (index, known position [m], encoder position at the passage [m]), the encoder position
    interpolated linearly at the crossing's fraction of the sample (what an on-board unit that
    time-stamps the passage against its odometer reports); else None. At most one telegram per
    sample (the nearest balise crossed first; balises are tens of metres apart)."""

    def __init__(self, positions_m, jitter_std_m: float = 0.01, seed: int = 0):
        self.positions = tuple(float(b) for b in positions_m)
        self.sd = float(jitter_std_m)
        self._rng = np.random.default_rng([int(seed), 3])
        self._det = [self._draw(b) for b in self.positions]   # the next passage's detection points

    def _draw(self, b):
        return b + (float(self._rng.standard_normal()) * self.sd if self.sd > 0.0 else 0.0)

    def step(self, x_prev, x_now, enc_prev, enc_now):
        if not (math.isfinite(x_prev) and math.isfinite(x_now)) or x_now == x_prev:
            return None
        best = None
        for i, xd in enumerate(self._det):
            if (x_prev - xd) * (x_now - xd) < 0.0 or x_now == xd:
                f = (xd - x_prev) / (x_now - x_prev)
                if best is None or f < best[1]:
                    best = (i, f)
        if best is None:
            return None
        i, f = best
        self._det[i] = self._draw(self.positions[i])
        return i, self.positions[i], enc_prev + f * (enc_now - enc_prev)
