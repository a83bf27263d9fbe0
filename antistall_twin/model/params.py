"""Parameters of the anti-stall valve command system (Tudosie & Olteanu, eqs. (1)-(13)).

All values SI: Pa (absolute unless a name says gauge), m, m^2, m^3, kg, N/m, N s/m, kg/m^3.
The paper gives no numbers; the defaults are the calibrated set of docs/model-notes.md (anti-stall)
(found by ``python -m antistall_twin.analysis.calibrate``).

``AntistallParams.from_dict`` accepts the nested layout of config/antistall.yaml (``drossel1.d1``,
``actuator.S_C`` ...) or flat field names (``d1``, ``S_C``). A bad value raises
:class:`ParameterError` (a ValueError) with ``key`` (dotted YAML name), ``value`` and ``accepted``.
"""
from dataclasses import dataclass, fields, asdict, replace
import math

from twin_spec import ParameterError

__all__ = ["AntistallParams", "ParameterError", "GROUPS", "DEFAULTS", "nested_defaults"]


# flat field -> (YAML group, unit, constraint kind). Constraint kinds:
#   "pos": > 0, "nonneg": >= 0, "unit": in (0, 1], "gt1": > 1
_SPEC = {
    # fluid
    "rho": ("fluid", "kg/m^3", "pos"),        # air density in the orifice laws (1)-(5)
    "kappa": ("fluid", "-", "gt1"),           # isentropic exponent: beta = 1/(kappa p)
    "delta_p": ("fluid", "Pa", "pos"),        # reg_root transition half-width (laminar region)
    # operating point (nominal inputs u = (p2*, p_H))
    "p2_0": ("operating_point", "Pa abs", "pos"),
    "pH_0": ("operating_point", "Pa abs", "pos"),
    # drossel 1: compressor -> chamber C, eq. (1)
    "mu_d1": ("drossel1", "-", "unit"),
    "d1": ("drossel1", "m", "pos"),
    # variable drossel 7: C -> B, eq. (2), opening (u_s - u) preset by the adjusting bolt
    "mu_7": ("drossel7", "-", "unit"),
    "b7": ("drossel7", "m", "pos"),
    "s7": ("drossel7", "m", "nonneg"),
    # nozzle 9 / flap 11: C -> B through the curtain pi*d3*(x_s - x), eq. (3)
    "mu_3": ("nozzle", "-", "unit"),
    "d3": ("nozzle", "m", "pos"),
    "x_s": ("nozzle", "m", "pos"),
    # drossel 6: C -> A (dead end), eq. (4)
    "mu_d6": ("drossel6", "-", "unit"),
    "d6": ("drossel6", "m", "pos"),
    # drossel 8: B -> ambient p_H, eq. (5)
    "mu_d8": ("drossel8", "-", "unit"),
    "d8": ("drossel8", "m", "pos"),
    # two-sylphon sensor, eqs. (6)-(9), (11)
    "S_A": ("sensor", "m^2", "pos"),
    "S_B": ("sensor", "m^2", "pos"),
    "k_s": ("sensor", "N/m", "pos"),
    "V_A0": ("sensor", "m^3", "pos"),
    "V_B0": ("sensor", "m^3", "pos"),
    # actuator, eqs. (10), (12), (13)
    "S_C": ("actuator", "m^2", "pos"),
    "V_C0": ("actuator", "m^3", "pos"),
    "m1": ("actuator", "kg", "pos"),
    "xi": ("actuator", "N s/m", "nonneg"),
    "xi_low": ("actuator", "N s/m", "nonneg"),
    "xi_high": ("actuator", "N s/m", "nonneg"),
    "k_el": ("actuator", "N/m", "pos"),
    "F0": ("actuator", "N", "nonneg"),
    "y_max": ("actuator", "m", "pos"),
    "k_stop": ("actuator", "N/m", "pos"),
}

GROUPS = sorted({g for g, _, _ in _SPEC.values()})

_ACCEPT = {"pos": "> 0", "nonneg": ">= 0", "unit": "in (0, 1]", "gt1": "> 1"}


@dataclass(frozen=True)
class AntistallParams:
    """Parameter set of the non-linear model (1)-(13); SI units (see field comments).

    Defaults: the fig. 5 calibration (docs/model-notes.md (anti-stall), "Default set").
    """
    rho: float = 3.5            # kg/m^3, air density used in sqrt(2/rho) of (1)-(5)
    kappa: float = 1.4          # -, isentropic exponent; compressibility beta = 1/(kappa p)
    delta_p: float = 500.0      # Pa, reg_root half-width: below it the orifice law is laminar-like
    p2_0: float = 5.0e5         # Pa abs, nominal compressor delivery total pressure p2*
    pH_0: float = 101325.0      # Pa abs, nominal ambient pressure p_H
    mu_d1: float = 0.62         # -, discharge coefficient of drossel 1
    d1: float = 1.0e-3          # m, diameter of drossel 1
    mu_7: float = 0.6           # -, discharge coefficient of drossel 7
    b7: float = 2.0e-3          # m, width of the variable drossel 7
    s7: float = 0.02e-3         # m, opening u_s - u of drossel 7 (adjusting bolt)
    mu_3: float = 0.6           # -, discharge coefficient of the nozzle-flap curtain
    d3: float = 1.2e-3          # m, nozzle diameter (curtain width b3 = pi d3)
    x_s: float = 0.15e-3        # m, nozzle-flap gap at x = 0
    mu_d6: float = 0.62         # -, discharge coefficient of drossel 6
    d6: float = 0.6e-3          # m, diameter of drossel 6
    mu_d8: float = 0.62         # -, discharge coefficient of drossel 8
    d8: float = 1.0e-3          # m, diameter of drossel 8
    S_A: float = 1.0e-4         # m^2, plateau area on the sylphon A side
    S_B: float = 6.0e-4         # m^2, plateau area on the sylphon B side
    k_s: float = 5.0e5          # N/m, sylphons' elastic constant
    V_A0: float = 10.0e-6       # m^3, volume of chamber A at x = 0
    V_B0: float = 10.0e-6       # m^3, volume of chamber B at x = 0
    S_C: float = 40.0e-4        # m^2, actuator piston area (paper: 30-50 cm^2)
    V_C0: float = 71.94e-6       # m^3, volume of chamber C at y = 0
    m1: float = 0.4             # kg, piston + rod mass
    xi: float = 9.823e4           # N s/m, friction coefficient used by the plant
    xi_low: float = 2.632e4       # N s/m, fig. 5 low-friction case
    xi_high: float = 9.823e4      # N s/m, fig. 5 high-friction case
    k_el: float = 1.235e5         # N/m, actuator spring constant
    F0: float = 775.1           # N, spring preload (rod at y = 0 until S_C (p_C - p_H) > F0)
    y_max: float = 10.0e-3      # m, rod stroke (end stops at 0 and y_max)
    k_stop: float = 1.0e8       # N/m, end-stop contact stiffness

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            group, unit, kind = _SPEC[f.name]
            key = f"{group}.{f.name}"
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(key, v, f"a number {_ACCEPT[kind]} {unit}")
            v = float(v)
            if not math.isfinite(v):
                raise ParameterError(key, v, f"a finite number {_ACCEPT[kind]} {unit}")
            ok = {"pos": v > 0.0, "nonneg": v >= 0.0, "unit": 0.0 < v <= 1.0,
                  "gt1": v > 1.0}[kind]
            if not ok:
                raise ParameterError(key, v, f"{_ACCEPT[kind]} {unit}")
            object.__setattr__(self, f.name, v)
        if not self.p2_0 > self.pH_0:
            raise ParameterError("operating_point.p2_0", self.p2_0,
                                 f"> operating_point.pH_0 = {self.pH_0:g} Pa abs")

    # ------------------------------------------------------------------ conversions
    @classmethod
    def from_dict(cls, d=None, **overrides):
        """Build from a nested ({group: {name: value}}) or flat ({name: value}) dict.

        Unknown keys raise ParameterError (accepted: the names of config/antistall.yaml).
        """
        flat = {}
        for k, v in dict(d or {}).items():
            if isinstance(v, dict):
                if k not in GROUPS:
                    raise ParameterError(k, "{...}", "a group of " + ", ".join(GROUPS))
                for kk, vv in v.items():
                    if kk not in _SPEC or _SPEC[kk][0] != k:
                        names = [n for n, s in _SPEC.items() if s[0] == k]
                        raise ParameterError(f"{k}.{kk}", vv, "a key of " + ", ".join(names))
                    flat[kk] = vv
            else:
                name = k.split(".")[-1]
                if name not in _SPEC or ("." in k and k.split(".")[0] != _SPEC[name][0]):
                    raise ParameterError(k, v, "a parameter name of AntistallParams")
                flat[name] = v
        flat.update(overrides)
        return cls(**flat)

    def to_dict(self, nested=True):
        """Nested {group: {name: value}} (the YAML layout) or flat dict."""
        flat = asdict(self)
        if not nested:
            return flat
        out = {}
        for name, v in flat.items():
            out.setdefault(_SPEC[name][0], {})[name] = v
        return out

    def replace(self, **kw):
        """A copy with some fields changed (validated again)."""
        return replace(self, **kw)

    @staticmethod
    def unit(name):
        """Unit text of a field."""
        return _SPEC[name][1]

    @staticmethod
    def key(name):
        """Dotted YAML key of a field."""
        return f"{_SPEC[name][0]}.{name}"


DEFAULTS = AntistallParams()


def nested_defaults():
    """The default set as the nested dict of config/antistall.yaml's antistall_plant section."""
    return DEFAULTS.to_dict(nested=True)
