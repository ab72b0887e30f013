"""Physical units of the numeric capability attributes.

A quantity is a number in an attribute's unit, or a string such as ``"0.4 t"`` or
``"2.5 m"`` that is converted to it. Units belong to a dimension (mass, length…);
converting between dimensions is an error, as is a unit nobody knows.

An attribute's unit comes from its declaration or, failing that, from the suffix of
its name: ``payload_kg`` is in kg, ``speed_m_s`` in m/s, ``footprint_m2`` in m².
"""

from __future__ import annotations

import math
import re

# unit spelling -> (dimension, factor to the dimension's base unit)
_UNITS: dict[str, tuple[str, float]] = {
    # mass (kg)
    "kg": ("mass", 1.0), "g": ("mass", 1e-3), "t": ("mass", 1000.0), "tonne": ("mass", 1000.0),
    "lb": ("mass", 0.45359237), "lbs": ("mass", 0.45359237),
    # length (m)
    "m": ("length", 1.0), "cm": ("length", 0.01), "mm": ("length", 1e-3), "km": ("length", 1000.0),
    "ft": ("length", 0.3048), "in": ("length", 0.0254),
    # area (m2)
    "m2": ("area", 1.0), "m^2": ("area", 1.0), "cm2": ("area", 1e-4), "ft2": ("area", 0.09290304),
    # speed (m/s)
    "m/s": ("speed", 1.0), "km/h": ("speed", 1 / 3.6), "mph": ("speed", 0.44704),
    # time (s)
    "s": ("time", 1.0), "min": ("time", 60.0), "h": ("time", 3600.0),
    # force (N)
    "n": ("force", 1.0), "kn": ("force", 1000.0), "lbf": ("force", 4.4482216152605),
    # energy (Wh)
    "wh": ("energy", 1.0), "kwh": ("energy", 1000.0),
    # power (W)
    "w": ("power", 1.0), "kw": ("power", 1000.0),
    # angle (deg)
    "deg": ("angle", 1.0), "rad": ("angle", 180.0 / math.pi),
    # ratio (%)
    "%": ("ratio", 1.0), "pct": ("ratio", 1.0),
    # pressure (Pa)
    "pa": ("pressure", 1.0), "kpa": ("pressure", 1000.0), "bar": ("pressure", 1e5),
}

_CANONICAL = {
    "kg": "kg", "g": "g", "t": "t", "tonne": "t", "lb": "lb", "lbs": "lb",
    "m": "m", "cm": "cm", "mm": "mm", "km": "km", "ft": "ft", "in": "in",
    "m2": "m2", "m^2": "m2", "cm2": "cm2", "ft2": "ft2",
    "m/s": "m/s", "km/h": "km/h", "mph": "mph", "s": "s", "min": "min", "h": "h",
    "n": "N", "kn": "kN", "lbf": "lbf", "wh": "Wh", "kwh": "kWh", "w": "W", "kw": "kW",
    "deg": "deg", "rad": "rad", "%": "%", "pct": "%", "pa": "Pa", "kpa": "kPa", "bar": "bar",
}

_QUANTITY = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A unit that is unknown, or of another dimension than expected."""


def known_units() -> list[str]:
    """Every canonical unit spelling, sorted (for messages)."""
    return sorted(set(_CANONICAL.values()))


def canonical_unit(unit: str) -> str:
    """The canonical spelling of ``unit``; raises :class:`UnitError` if unknown."""
    key = unit.strip().lower().replace("²", "2").replace(" ", "")
    if key not in _UNITS:
        raise UnitError(f"unit '{unit}' is not known (known units: {', '.join(known_units())})")
    return _CANONICAL[key]


def dimension(unit: str) -> str:
    """The dimension of ``unit`` (``"mass"``, ``"length"``…); raises :class:`UnitError` if unknown."""
    return _UNITS[canonical_unit(unit).lower()][0]


def unit_from_name(name: str) -> str | None:
    """The unit an attribute name ends in (``payload_kg`` -> ``kg``), or None.

    The last two parts joined by ``/`` are tried first (``speed_m_s`` -> m/s), then the last
    part unless it is ``in``, ``min`` or ``t`` (those are never taken from a name).
    """
    parts = name.lower().split("_")
    if len(parts) >= 3:
        two = parts[-2] + "/" + parts[-1]  # speed_m_s -> m/s, speed_km_h -> km/h
        if two in _UNITS:
            return _CANONICAL[two]
    if len(parts) >= 2 and parts[-1] in _UNITS and parts[-1] not in {"in", "min", "t"}:
        return _CANONICAL[parts[-1]]
    return None


def convert(value: float, from_unit: str, to_unit: str) -> float:
    """``value`` in ``from_unit`` expressed in ``to_unit`` (same dimension only)."""
    src, dst = canonical_unit(from_unit), canonical_unit(to_unit)
    (dim_a, fa), (dim_b, fb) = _UNITS[src.lower()], _UNITS[dst.lower()]
    if dim_a != dim_b:
        raise UnitError(f"cannot convert {src} ({dim_a}) to {dst} ({dim_b})")
    return value * fa / fb


def parse_quantity(value: object, unit: str | None) -> float:
    """A number, or a ``"<number> <unit>"`` string, as a float in ``unit``.

    With ``unit=None`` (a dimensionless attribute) only plain numbers are accepted. Booleans,
    other types, NaN and ±infinity raise :class:`UnitError`; the range of the attribute is its
    kind's to check (:mod:`app.engine.capabilities.number`).
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        match = _QUANTITY.match(value)
        if not match:
            raise UnitError(f"'{value}' is not a number with an optional unit (e.g. '2.5 m')")
        number, given = float(match.group(1)), match.group(2)
        if given:
            if unit is None:
                raise UnitError(f"'{value}' has a unit but the attribute is dimensionless")
            number = convert(number, given, unit)
    else:
        raise UnitError(f"expected a number or a string like '2.5 m', got {type(value).__name__}")
    if not math.isfinite(number):
        raise UnitError(f"{value!r} is not a finite number")
    return number
