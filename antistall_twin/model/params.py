"""Parameters of the anti-stall valve command system (Tudosie & Olteanu, eqs. (1)-(13)).

All values SI: Pa (absolute unless a name says gauge), m, m^2, m^3, kg, N/m, N s/m, kg/m^3.
The paper gives no numbers; the defaults are the calibrated set of docs/model-notes.md (anti-stall)
(found by ``python -m antistall_twin.analysis.calibrate``).

``AntistallParams.from_dict`` accepts the nested layout of config/antistall.yaml (``drossel1.d1``,
``actuator.S_C`` ...) or flat field names (``d1``, ``S_C``). A bad value raises
:class:`ParameterError` (a ValueError) with ``key`` (dotted YAML name), ``value`` and ``accepted``.
"""
from dataclasses import dataclass, field, fields, asdict, replace

from twin_spec import ParameterError, check_value, cross_field_check, param, require_order

__all__ = ["AntistallParams", "ParameterError", "GROUPS", "DEFAULTS"]


def _f(default, group, **kw):
    """A twin_spec ``param`` field that also names its YAML group (``actuator``): the dotted key
    is ``<group>.<field>`` (twin_runtime.params.flatten_specs reads ``group`` too)."""
    f = param(default, **kw)
    return field(default=default, metadata={**f.metadata, "group": group})


class GroupedParams:
    """Mixin of a frozen dataclass of :func:`_f` fields (each names its YAML group): the range of
    every field (key ``group.name``) and ``_check`` (cross-field) at construction; ``from_dict``
    and ``to_dict`` in the nested ({group: {name: value}}) or flat layout."""

    def __post_init__(self):
        for f in fields(self):
            v = check_value(f"{f.metadata['group']}.{f.name}", getattr(self, f.name), f.metadata)
            object.__setattr__(self, f.name, v)
        cross_field_check(self._check, {f"{f.metadata['group']}.{f.name}": f.metadata
                                        for f in fields(self)})

    def _check(self):
        """Cross-field checks (override)."""

    @classmethod
    def from_dict(cls, d=None, **overrides):
        """Build from a nested ({group: {name: value}}) or flat ({name: value}, or ``group.name``)
        dict. Unknown keys raise ParameterError (accepted: the names of config/antistall.yaml)."""
        group_of = {f.name: f.metadata["group"] for f in fields(cls)}
        groups = sorted(set(group_of.values()))
        flat = {}
        for k, v in dict(d or {}).items():
            if isinstance(v, dict):
                if k not in groups:
                    raise ParameterError(k, "{...}", "a group of " + ", ".join(groups))
                for kk, vv in v.items():
                    if group_of.get(kk) != k:
                        names = [n for n, g in group_of.items() if g == k]
                        raise ParameterError(f"{k}.{kk}", vv, "a key of " + ", ".join(names))
                    flat[kk] = vv
            else:
                name = k.split(".")[-1]
                if name not in group_of or ("." in k and k.split(".")[0] != group_of[name]):
                    raise ParameterError(k, v, f"a parameter name of {cls.__name__}")
                flat[name] = v
        flat.update(overrides)
        return cls(**flat)

    def to_dict(self, nested=True):
        """Nested {group: {name: value}} (the YAML layout) or flat dict."""
        flat = asdict(self)
        if not nested:
            return flat
        out = {}
        for f in fields(self):
            out.setdefault(f.metadata["group"], {})[f.name] = flat[f.name]
        return out


@dataclass(frozen=True)
class AntistallParams(GroupedParams):
    """Parameter set of the non-linear model (1)-(13); SI units (see field comments).

    Defaults: the fig. 5 calibration (docs/model-notes.md (anti-stall), "Default set").
    """
    rho: float = _f(3.5, "fluid", lo=0.0, unit="kg/m^3",
                    description="air density used in sqrt(2/rho) of (1)-(5)")
    kappa: float = _f(1.4, "fluid", lo=1.0, unit="",
                    description="isentropic exponent; compressibility beta = 1/(kappa p)")
    delta_p: float = _f(500.0, "fluid", lo=0.0, unit="Pa",
                    description="reg_root half-width: below it the orifice law is laminar-like")
    p2_0: float = _f(5.0e5, "operating_point", lo=0.0, unit="Pa abs", typical=(1.5e5, 4.0e6),
                    description="nominal compressor delivery total pressure p2*")
    pH_0: float = _f(101325.0, "operating_point", lo=0.0, unit="Pa abs", typical=(2.0e4, 1.1e5),
                    description="nominal ambient pressure p_H")
    mu_d1: float = _f(0.62, "drossel1", lo=0.0, hi=1.0, unit="",
                    description="discharge coefficient of drossel 1")
    d1: float = _f(1.0e-3, "drossel1", lo=0.0, unit="m", typical=(1e-4, 1e-2),
                    description="diameter of drossel 1")
    mu_7: float = _f(0.6, "drossel7", lo=0.0, hi=1.0, unit="",
                    description="discharge coefficient of drossel 7")
    b7: float = _f(2.0e-3, "drossel7", lo=0.0, unit="m", typical=(1e-4, 1e-2),
                    description="width of the variable drossel 7")
    s7: float = _f(0.02e-3, "drossel7", lo=0.0, lo_open=False, unit="m",
                    description="opening u_s - u of drossel 7 (adjusting bolt)")
    mu_3: float = _f(0.6, "nozzle", lo=0.0, hi=1.0, unit="",
                    description="discharge coefficient of the nozzle-flap curtain")
    d3: float = _f(1.2e-3, "nozzle", lo=0.0, unit="m", typical=(1e-4, 1e-2),
                    description="nozzle diameter (curtain width b3 = pi d3)")
    x_s: float = _f(0.15e-3, "nozzle", lo=0.0, unit="m",
                    description="nozzle-flap gap at x = 0")
    mu_d6: float = _f(0.62, "drossel6", lo=0.0, hi=1.0, unit="",
                    description="discharge coefficient of drossel 6")
    d6: float = _f(0.6e-3, "drossel6", lo=0.0, unit="m", typical=(1e-4, 1e-2),
                    description="diameter of drossel 6")
    mu_d8: float = _f(0.62, "drossel8", lo=0.0, hi=1.0, unit="",
                    description="discharge coefficient of drossel 8")
    d8: float = _f(1.0e-3, "drossel8", lo=0.0, unit="m", typical=(1e-4, 1e-2),
                    description="diameter of drossel 8")
    S_A: float = _f(1.0e-4, "sensor", lo=0.0, unit="m^2", typical=(1e-6, 1e-2),
                    description="plateau area on the sylphon A side")
    S_B: float = _f(6.0e-4, "sensor", lo=0.0, unit="m^2", typical=(1e-6, 1e-2),
                    description="plateau area on the sylphon B side")
    k_s: float = _f(5.0e5, "sensor", lo=0.0, unit="N/m",
                    description="sylphons' elastic constant")
    V_A0: float = _f(10.0e-6, "sensor", lo=0.0, unit="m^3", typical=(1e-7, 1e-3),
                    description="volume of chamber A at x = 0")
    V_B0: float = _f(10.0e-6, "sensor", lo=0.0, unit="m^3", typical=(1e-7, 1e-3),
                    description="volume of chamber B at x = 0")
    S_C: float = _f(40.0e-4, "actuator", lo=0.0, unit="m^2", typical=(1e-4, 1e-2),
                    description="actuator piston area (paper: 30-50 cm^2)")
    V_C0: float = _f(71.94e-6, "actuator", lo=0.0, unit="m^3", typical=(1e-7, 1e-3),
                    description="volume of chamber C at y = 0")
    m1: float = _f(0.4, "actuator", lo=0.0, unit="kg", typical=(0.01, 10.0),
                    description="piston + rod mass")
    xi: float = _f(9.823e4, "actuator", lo=0.0, lo_open=False, unit="N s/m",
                    description="friction coefficient used by the plant")
    xi_low: float = _f(2.632e4, "actuator", lo=0.0, lo_open=False, unit="N s/m",
                    description="fig. 5 low-friction case")
    xi_high: float = _f(9.823e4, "actuator", lo=0.0, lo_open=False, unit="N s/m",
                    description="fig. 5 high-friction case")
    k_el: float = _f(1.235e5, "actuator", lo=0.0, unit="N/m",
                    description="actuator spring constant")
    F0: float = _f(775.1, "actuator", lo=0.0, lo_open=False, unit="N",
                    description="spring preload (rod at y = 0 until S_C (p_C - p_H) > F0)")
    y_max: float = _f(10.0e-3, "actuator", lo=0.0, unit="m", typical=(1e-3, 0.1),
                    description="rod stroke (end stops at 0 and y_max)")
    k_stop: float = _f(1.0e8, "actuator", lo=0.0, unit="N/m",
                    description="end-stop contact stiffness")

    def _check(self):
        require_order("operating_point.p2_0", self.p2_0, ">", "operating_point.pH_0", self.pH_0,
                      "Pa abs")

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


#: flat field -> (YAML group, unit): read from the fields' metadata
_SPEC = {f.name: (f.metadata["group"], f.metadata["unit"] or "-") for f in fields(AntistallParams)}
GROUPS = sorted({g for g, _ in _SPEC.values()})

DEFAULTS = AntistallParams()

