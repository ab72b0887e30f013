"""The ``number`` kind: a quantity in a unit (payload, reach, speed…).

**Declaration** ``{"kind": "number", "unit": "kg", "min": 0}``: the unit defaults to the one
the attribute's name ends in (``reach_m`` is in m, :mod:`app.engine.units`); ``min`` and
``max`` (in that unit, optional) are the physically possible range. **A capability** is a
number or a string with a unit (``"0.5 t"``), converted to the attribute's unit.
**A requirement** ``{"min": 400, "max": "1 t"}`` takes either bound or both; a bare value
means ``min``. Values and bounds outside the declared range are refused
(``-500 kg is impossible: must be ≥ 0 kg``), as are unknown units and units of another
dimension.

**Judging.** The relative headroom is ``h = (value − min) / |min|`` for ``min`` and
``(max − value) / |max|`` for ``max`` (a bound of 0 uses 1 unit as the scale); the
requirement passes when ``h ≥ −10⁻⁶`` on both sides (float32, relative tolerance: so
``"0.4 t"`` meets ``min 400 kg``). A passed requirement's fit is the rules' margin curve of
``h`` (the smaller side's); with both bounds (a range) ``h`` is capped at the curve's
``over_start``: a range has no over-qualification. A robot that does not state the
attribute fails. **Margin**: the smaller side's ``h``, at least −1 (−1 when not stated).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, field_validator, model_validator

from ..arrays import AnyFloatArray, BoolArray, FloatArray
from ..units import UnitError, canonical_unit, parse_quantity, unit_from_name
from .base import Arrays, AttributeBase, CapabilityKind, Curve, KindForm, Requirement, fmt, register, widget

TOLERANCE = 1e-6
"""Relative tolerance of number comparisons (float32 blocks; unit conversions are inexact)."""


class NumberAttribute(AttributeBase):
    """A quantity; ``unit`` defaults to the unit the name ends in (``reach_m``); ``min``/``max``:
    the physically possible range in that unit (values and requirement bounds outside it are refused)."""

    kind: Literal["number"] = "number"
    unit: str | None = None
    min: float | None = Field(None, strict=True, allow_inf_nan=False, description="Smallest possible value, in the unit.")
    max: float | None = Field(None, strict=True, allow_inf_nan=False, description="Largest possible value, in the unit.")

    @field_validator("unit")
    @classmethod
    def _known_unit(cls, value: str | None) -> str | None:
        if value is None or value == "":
            return None
        try:
            return canonical_unit(value)
        except UnitError as exc:
            raise ValueError(str(exc)) from None

    @model_validator(mode="after")
    def _ordered(self) -> NumberAttribute:
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min {self.min:g} is greater than max {self.max:g}")
        return self


@dataclass(frozen=True)
class NumberRequirement(Requirement):
    """Bounds in the attribute's ``unit``; None: no bound on that side."""

    attribute: str
    min: float | None
    max: float | None
    unit: str | None
    hard: bool = True
    weight: float = 1.0


def _range_problem(spec: NumberAttribute, x: float) -> str | None:
    """Why ``x`` lies outside the attribute's declared range, or None."""
    if spec.min is not None and x < spec.min:
        return f"must be ≥ {fmt(spec.min, spec.unit)}"
    if spec.max is not None and x > spec.max:
        return f"must be ≤ {fmt(spec.max, spec.unit)}"
    return None


def _relative(v: npt.NDArray[np.float32], bound: FloatArray, present: BoolArray, sign: float) -> npt.NDArray[np.float32]:
    """Relative headroom (k, n), float32, of values ``v`` (1, n) to the bounds (k,) that are
    ``present`` (NaN elsewhere); negative when failing; ``sign`` −1 for a ``max``."""
    b = np.where(present, bound, 0.0)
    inv = (sign / np.where(np.abs(b) > 0, np.abs(b), 1.0)).astype(np.float32)[:, None]
    h = v - b.astype(np.float32)[:, None]
    h *= inv
    return h


def _values(robots: Arrays) -> npt.NDArray[np.float32]:
    return np.where(robots["has"], robots["value"], 0.0).astype(np.float32)[None, :]


@register
class NumberKind(CapabilityKind[NumberAttribute, NumberRequirement]):
    name = "number"
    attribute = NumberAttribute
    requirement_type = NumberRequirement
    requirement_keys = ("min", "max")
    bare_key = "min"

    def bind(self, name: str, spec: NumberAttribute) -> NumberAttribute:
        """The unit from the name (``reach_m``: m) where the declaration gives none."""
        return spec if spec.unit is not None else spec.model_copy(update={"unit": unit_from_name(name)})

    def info(self, spec: NumberAttribute) -> dict[str, Any]:
        return {"unit": spec.unit, "min": spec.min, "max": spec.max}

    def hint(self, spec: NumberAttribute) -> str:
        parts = ["number"]
        if spec.unit:
            parts.append(f"in {spec.unit}")
        if spec.min is not None and spec.max is not None:
            parts.append(f"{spec.min:g} … {spec.max:g}")
        elif spec.min is not None:
            parts.append(f"≥ {spec.min:g}")
        elif spec.max is not None:
            parts.append(f"≤ {spec.max:g}")
        return ", ".join(parts)

    def form(self, spec: NumberAttribute) -> KindForm:
        unit = f" ({spec.unit})" if spec.unit else ""
        example = 'e.g. 500 or "0.5 t"' if spec.unit else "e.g. 500"
        return KindForm(judged=True, bare_key=self.bare_key, value=widget(None, f"Value{unit}", "quantity", example),
                        requirement=[widget("min", f"At least{unit}", "quantity"), widget("max", f"At most{unit}", "quantity")])

    def _quantity(self, spec: NumberAttribute, value: Any) -> float:
        try:
            return parse_quantity(value, spec.unit)
        except UnitError as exc:
            raise ValueError(str(exc)) from None

    def capability(self, spec: NumberAttribute, value: Any) -> float:
        """A float in the attribute's unit, inside its range."""
        x = self._quantity(spec, value)
        problem = _range_problem(spec, x)
        if problem:
            raise ValueError(f"{fmt(x, spec.unit)} is impossible: {problem}")
        return x

    def parse(self, name: str, spec: NumberAttribute, body: dict[str, Any], hard: bool, weight: float) -> NumberRequirement:
        bounds: dict[str, float | None] = {"min": None, "max": None}
        for key in bounds:
            if body.get(key) is None:
                continue
            x = bounds[key] = self._quantity(spec, body[key])
            problem = _range_problem(spec, x)
            if problem:
                raise ValueError(f"{key} {fmt(x, spec.unit)} is impossible: {problem}")
        lo, hi = bounds["min"], bounds["max"]
        if lo is None and hi is None:
            raise ValueError("a number requirement needs min or max")
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"min {lo:g} is greater than max {hi:g}")
        return NumberRequirement(name, lo, hi, spec.unit, hard, weight)

    def arrays(self, reqs: Sequence[NumberRequirement], values: Sequence[Any]) -> tuple[Arrays, Arrays]:
        lo = np.array([np.nan if r.min is None else r.min for r in reqs])
        hi = np.array([np.nan if r.max is None else r.max for r in reqs])
        has = np.array([v is not None for v in values], dtype=bool)
        value = np.array([v if v is not None else np.nan for v in values], dtype=np.float64)
        return {"lo": lo, "hi": hi}, {"value": value, "has": has}

    def evaluate(self, reqs: Arrays, robots: Arrays, curve: Curve) -> tuple[AnyFloatArray, BoolArray]:
        v, has, lo, hi = _values(robots), robots["has"], reqs["lo"], reqs["hi"]
        fit: AnyFloatArray | None = None
        ok: BoolArray | None = None
        both = (~np.isnan(lo) & ~np.isnan(hi))[:, None]
        for bound, sign in ((lo, 1.0), (hi, -1.0)):
            present = ~np.isnan(bound)
            if not present.any():
                continue
            h = _relative(v, bound, present, sign)
            passed = h >= np.float32(-TOLERANCE)
            if both.any():  # a range has no over-qualification: the other bound limits it
                h = np.where(both, np.minimum(h, np.float32(curve.over_start)), h)
            side = curve.fit(h)
            if not present.all():
                side[~present] = 1.0
                passed[~present] = True
            fit = side if fit is None else np.minimum(fit, side)
            ok = passed if ok is None else ok & passed
        assert fit is not None and ok is not None, "a number requirement has min or max"
        if not has.all():
            ok &= has[None, :]
        fit[~ok] = 0.0
        return fit, ok

    def margin(self, reqs: Arrays, robots: Arrays) -> AnyFloatArray:
        v = _values(robots)
        out = np.full((len(reqs["lo"]), v.shape[1]), np.inf, dtype=np.float32)
        for bound, sign in ((reqs["lo"], 1.0), (reqs["hi"], -1.0)):
            present = ~np.isnan(bound)
            if present.any():
                out = np.where(present[:, None], np.minimum(out, _relative(v, bound, present, sign)), out)
        np.maximum(out, np.float32(-1.0), out=out)
        out[:, ~robots["has"]] = -1.0
        return out

    def describe(self, req: NumberRequirement) -> str:
        if req.min is not None and req.max is not None:
            return f"{fmt(req.min, req.unit)} … {fmt(req.max, req.unit)}"
        if req.min is not None:
            return f"≥ {fmt(req.min, req.unit)}"
        assert req.max is not None, "a number requirement has min or max"
        return f"≤ {fmt(req.max, req.unit)}"

    def explain(self, req: NumberRequirement, value: Any) -> dict[str, Any]:
        """``margin`` in the unit (value − min, max − value: the side that is relatively tighter) and ``relative_margin``."""
        if value is None:
            return {"value": None, "value_text": "(not stated)", "margin": None}
        sides = [(value - b, b) for b in (req.min,) if b is not None] + [(b - value, b) for b in (req.max,) if b is not None]
        margin, bound = min(sides, key=lambda s: s[0] / (abs(s[1]) or 1.0))
        return {"value": value, "value_text": fmt(value, req.unit), "margin": round(margin, 6),
                "relative_margin": round(margin / (abs(bound) or 1.0), 4)}

    def best(self, req: NumberRequirement, values: Sequence[Any]) -> str:
        stated = [v for v in values if v is not None]
        if not stated:
            return f"no robot states {req.attribute}"
        if req.min is not None and (req.max is None or max(stated) < req.min):
            return f"the strongest robot has {max(stated):.6g} {req.unit or ''}".rstrip()
        return f"the lowest robot has {min(stated):.6g} {req.unit or ''}".rstrip()
