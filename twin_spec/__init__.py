"""Declarative parameter specifications, shared by the models, the controllers and the runtime.

Pure Python (no numpy, no ROS, no files): ``model/`` and ``control/`` import it; the runtime turns the
same metadata into its one-line errors and into ROS 2 ``ParameterDescriptor``s.

A parameter section is a frozen dataclass that mixes in :class:`Section`; each numeric field is made
with :func:`param` (default, accepted range, unit, integer or float, read-only or live-tunable, and
an optional one-line description):

    @dataclass(frozen=True)
    class BrakeGains(Section):
        _name = "brake"
        kp: float = param(2.0, 0.0, 100.0, lo_open=False, unit="1/s", tunable=True,
                          description="proportional gain on the speed error")

Building one with a bad value raises :class:`ParameterError` (``twin_spec.errors``: the package's
one user-input error, a ``ValueError``) in its short form, ``key`` dotted as ``<section>.<field>``,
``value`` and ``accepted`` (human text with the unit); the runtime places it in a file and node.
"""
from __future__ import annotations

import math
from dataclasses import field, fields

from .errors import ParameterError

__all__ = ["ParameterError", "IgnoredParametersWarning", "param", "accepted_text", "plausibility_hint",
           "cross_field_check", "cross_field_error", "require_order", "Section"]


class IgnoredParametersWarning(UserWarning):
    """A params file held keys that a loader (``load_params`` of a twin) does not use: other
    nodes' sections, a node's runtime keys. One line naming them; the loader also lists them."""


def param(default, lo=None, hi=None, *, lo_open=True, hi_open=False, unit="", integer=False,
          tunable=False, description="", typical=None, array=False):
    """A float (or int) dataclass field with its accepted range; lo/hi None = unbounded.

    lo_open/hi_open: whether the bound itself is excluded (default: lo excluded, hi included);
    unit: SI unit text ('' = dimensionless); integer: an int parameter; tunable: may be changed on a
    running node (a gain, a set-point), otherwise read only at start-up; description: one line;
    typical: (lo, hi), the values a real system of this kind has: a value inside the accepted range
    but outside this one is run, with a hint (:func:`plausibility_hint`);
    array: a non-empty list of floats (default a tuple), each element inside the range (a table).
    """
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open,
                                            "hi_open": hi_open, "unit": unit, "integer": integer,
                                            "tunable": tunable, "description": description,
                                            "typical": typical, "array": array})


#: scale factors tried to explain an implausible value: (factor, how, what was probably typed)
#: (factor, how, why, units it applies to: None for any), tried in this order
_SCALES = ((1e3, "x 1000", "tonnes, kPa or km typed?", None),
           (1e-3, "/ 1000", "grams, mm, ms or mPa typed?", None),
           (1e6, "x 1e6", "MPa typed?", None), (1e-6, "/ 1e6", "a micro-unit typed?", None),
           (1e2, "x 100", "a fraction typed for a percentage?", None),
           (1e-2, "/ 100", "a percentage typed for a fraction, or cm for m?", None),
           (1e5, "x 1e5", "bar typed?", ("Pa", "Pa abs")),
           (1e-4, "/ 1e4", "cm^2 typed for m^2?", ("m^2",)),
           (math.pi / 30.0, "x pi/30", "rpm typed for rad/s?", ("rad/s",)))


def plausibility_hint(key, v, md):
    """One-line hint for a valid value outside the field's ``typical`` range, else None.

    Names the key, the value with its unit, the typical range, and the scale (x 1000, / 100, ...)
    that would bring the value into it, where one does: a unit mix-up such as tonnes typed as kg.
    """
    typical = (md or {}).get("typical")
    if typical is None or isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    lo, hi = typical
    if lo <= v <= hi:
        return None
    unit = md.get("unit", "")
    u = (" " + unit) if unit else ""
    text = (f"hint: key '{key}' = {v:g}{u} is outside what such a system has "
            f"({lo:g}..{hi:g}{u})")
    for factor, how, why, units in _SCALES:
        if (units is None or unit in units) and lo <= v * factor <= hi:
            return f"{text}; {how} gives {v * factor:g}{u}: {why}"
    return text


def cross_field_error(key, value, accepted, other_key, other_value, other_accepted):
    """The ParameterError of a cross-field check between two fields (short form, naming ``key``),
    with the same refusal seen from the other field in ``.other`` (``other_key = other_value:
    accepted other_accepted``): the runtime names the key the user set, with its source
    (``twin_runtime.params.model_error_to_parameter_error``)."""
    err = ParameterError(key, value, accepted)
    err.other = ParameterError(other_key, other_value, other_accepted)
    return err


#: a relation between two values and the same relation read from the other side
_FLIPPED = {">": "<", ">=": "<=", "<": ">", "<=": ">="}
_HOLDS = {">": lambda a, b: a > b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b,
          "<=": lambda a, b: a <= b}


def require_order(key, value, op, other_key, other_value, unit="", why="") -> None:
    """A cross-field check ``value op other_value`` (op ``>``, ``>=``, ``<``, ``<=``) of two fields
    with the same ``unit``: else :func:`cross_field_error`, e.g. ``key 'valve.y_full' = 0.009:
    accepted > valve.y_crack = 2 m``, its ``.other`` ``key 'valve.y_crack' = 2.0: accepted <
    valve.y_full = 0.009 m``; ``why`` (`` (a deadband ...)``) ends both."""
    if _HOLDS[op](value, other_value):
        return
    u = f" {unit}" if unit else ""
    raise cross_field_error(key, value, f"{op} {other_key} = {other_value:g}{u}{why}",
                            other_key, other_value, f"{_FLIPPED[op]} {key} = {value:g}{u}{why}")


def cross_field_check(check, specs) -> None:
    """Run a section's cross-field check ``check()``; the ParameterError it raises for a value
    outside its field's ``typical`` range (``specs``: dotted key -> ``param`` metadata) carries
    that field's :func:`plausibility_hint` (``x 1e5 gives 500000 Pa abs: bar typed?``), as the
    load-time warning of a valid value would; so does its ``.other`` side (the other field's hint)."""
    try:
        check()
    except ParameterError as e:
        other = getattr(e, "other", None)
        named = _with_hint(e, specs)
        if other is not None:
            named.other = _with_hint(other, specs)
        if named is e:
            raise
        raise named from None


def _with_hint(e, specs):
    md = specs.get(e.key)
    hint = plausibility_hint(e.key, e.value, md) if md else None
    return e if hint is None else ParameterError(e.key, e.value, f"{e.accepted} ({hint})")


def accepted_text(md) -> str:
    """The accepted range of a ``param`` metadata mapping as text with its unit ('> 0 m')."""
    unit = md.get("unit", "")
    u = (" " + unit) if unit else ""
    parts = []
    if md.get("lo") is not None:
        parts.append(("> " if md.get("lo_open", True) else ">= ") + f"{md['lo']:g}{u}")
    if md.get("hi") is not None:
        parts.append(("< " if md.get("hi_open", False) else "<= ") + f"{md['hi']:g}{u}")
    if md.get("integer"):
        return "an integer " + " and ".join(parts) if parts else "an integer"
    if md.get("array"):
        return "a non-empty list of numbers" + (", each " + " and ".join(parts) if parts else u and f" in{u}")
    return " and ".join(parts) if parts else "a finite number" + (u and f" in{u}")


def check_value(key, v, md):
    """``v`` converted to the field's kind (int or float) if it is inside the range of ``md``;
    else ParameterError(key, v, accepted). An ``array`` field: a tuple of the checked floats."""
    if md.get("array"):
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) == 0:
            raise ParameterError(key, v, accepted_text(md))
        one = {k: val for k, val in md.items() if k != "array"}
        try:
            return tuple(check_value(key, e, one) for e in v)
        except ParameterError:
            raise ParameterError(key, list(v), accepted_text(md)) from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(key, v, accepted_text(md) if md else "a number")
    if md.get("integer"):
        if isinstance(v, float):
            if not v.is_integer():
                raise ParameterError(key, v, accepted_text(md))
            v = int(v)
    else:
        v = float(v)
    lo, hi = md.get("lo"), md.get("hi")
    if not math.isfinite(v) or (lo is not None and (v <= lo if md.get("lo_open", True) else v < lo)) \
            or (hi is not None and (v >= hi if md.get("hi_open", False) else v > hi)):
        raise ParameterError(key, v, accepted_text(md))
    return v


class Section:
    """Mixin for a frozen dataclass of ``param`` fields: range validation in __post_init__,
    from_dict/to_dict. ``_name`` is the section's key prefix (``vehicle``); cross-field checks go in
    ``_check``."""

    _name = ""

    def _key(self, name):
        return f"{self._name}.{name}" if self._name else name

    def __post_init__(self):
        for f in fields(self):
            v = check_value(self._key(f.name), getattr(self, f.name), f.metadata)
            object.__setattr__(self, f.name, v)
        cross_field_check(self._check, {self._key(f.name): f.metadata for f in fields(self)})

    def _check(self):
        """Cross-field checks (override)."""

    @classmethod
    def from_dict(cls, d):
        d = dict(d or {})
        known = [f.name for f in fields(cls)]
        for k in d:
            if k not in known:
                where = f" of '{cls._name}'" if cls._name else ""
                raise ParameterError(f"{cls._name}.{k}" if cls._name else k, d[k],
                                     f"a known key{where}: " + ", ".join(known))
        return cls(**d)

    def to_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}

