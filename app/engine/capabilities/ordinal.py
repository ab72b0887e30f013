"""The ``ordinal`` kind: ordered levels (``fixed < flat < uneven < rough``).

**Declaration** ``{"kind": "ordinal", "levels": ["fixed", "flat", "uneven", "rough"]}``: at
least two distinct levels, lowest first (compared without case). **A capability** is one
level. **A requirement** is ``{"min": "flat"}``, ``{"max": …}``, both, or ``{"equals": …}``;
a bare level means ``min``.

**Judging.** A robot passes when its level lies within the bounds (inclusive); one that
does not state the attribute fails. A passed requirement's fit is the rules' margin curve
of ``h`` = levels above the bound ÷ the steps of the scale (``levels − 1``), the smaller
side's; ``equals`` passes with fit 1. **Margin**: the smaller side's levels of headroom ÷
steps (negative below ``min`` or above ``max``), −1 when not stated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator

from ..arrays import AnyFloatArray, BoolArray
from .base import Arrays, AttributeBase, CapabilityKind, Curve, KindForm, Requirement, register, widget


class OrdinalAttribute(AttributeBase):
    """Ordered levels, lowest first (``fixed < flat < uneven < rough``)."""

    kind: Literal["ordinal"] = "ordinal"
    levels: list[Annotated[str, Field(min_length=1)]] = Field(min_length=2)

    @field_validator("levels")
    @classmethod
    def _unique(cls, value: list[str]) -> list[str]:
        lowered = [v.lower() for v in value]
        if len(set(lowered)) != len(lowered):
            raise ValueError("levels must be distinct")
        return value


@dataclass(frozen=True)
class OrdinalRequirement(Requirement):
    """Level indices into the attribute's ``levels``; ``min``/``max`` inclusive."""

    attribute: str
    min: int | None
    max: int | None
    levels: tuple[str, ...]
    hard: bool = True
    weight: float = 1.0


@register
class OrdinalKind(CapabilityKind[OrdinalAttribute, OrdinalRequirement]):
    name = "ordinal"
    attribute = OrdinalAttribute
    requirement_type = OrdinalRequirement
    requirement_keys = ("min", "max", "equals")
    bare_key = "min"

    def info(self, spec: OrdinalAttribute) -> dict[str, Any]:
        return {"levels": list(spec.levels)}

    def hint(self, spec: OrdinalAttribute) -> str:
        return "level: " + " < ".join(spec.levels)

    def form(self, spec: OrdinalAttribute) -> KindForm:
        levels = spec.levels
        return KindForm(judged=True, bare_key=self.bare_key, value=widget(None, "Level", "level", options=levels),
                        requirement=[widget(key, label, "level", options=levels)
                                     for key, label in (("min", "At least"), ("max", "At most"), ("equals", "Exactly"))])

    @staticmethod
    def level(spec: OrdinalAttribute, value: Any) -> int:
        """The index of level ``value`` (any case); ValueError naming the levels otherwise."""
        if isinstance(value, str):
            lowered = [lv.lower() for lv in spec.levels]
            if value.strip().lower() in lowered:
                return lowered.index(value.strip().lower())
        raise ValueError(f"{value!r} is not one of the levels {spec.levels}")

    def capability(self, spec: OrdinalAttribute, value: Any) -> int:
        """The level's index."""
        return self.level(spec, value)

    def parse(self, name: str, spec: OrdinalAttribute, body: dict[str, Any], hard: bool, weight: float) -> OrdinalRequirement:
        levels = tuple(spec.levels)
        if "equals" in body:
            if "min" in body or "max" in body:
                raise ValueError("use either equals or min/max")
            level = self.level(spec, body["equals"])
            return OrdinalRequirement(name, level, level, levels, hard, weight)
        lo = self.level(spec, body["min"]) if body.get("min") is not None else None
        hi = self.level(spec, body["max"]) if body.get("max") is not None else None
        if lo is None and hi is None:
            raise ValueError("an ordinal requirement needs min, max or equals")
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"min {spec.levels[lo]!r} is above max {spec.levels[hi]!r}")
        return OrdinalRequirement(name, lo, hi, levels, hard, weight)

    def arrays(self, reqs: Sequence[OrdinalRequirement], values: Sequence[Any]) -> tuple[Arrays, Arrays]:
        lo = np.array([-1 if r.min is None else r.min for r in reqs], dtype=np.int64)
        hi = np.array([-1 if r.max is None else r.max for r in reqs], dtype=np.int64)
        steps = np.array([len(r.levels) - 1 for r in reqs], dtype=np.int64)
        level = np.array([-1 if v is None else v for v in values], dtype=np.int64)
        return {"lo": lo, "hi": hi, "steps": steps}, {"level": level}

    def evaluate(self, reqs: Arrays, robots: Arrays, curve: Curve) -> tuple[AnyFloatArray, BoolArray]:
        """Bounds −1 = none; robot levels −1 = not stated."""
        lv = robots["level"][None, :]
        lo, hi = reqs["lo"][:, None], reqs["hi"][:, None]
        has_lo, has_hi = lo >= 0, hi >= 0
        ok = (lv >= 0) & (~has_lo | (lv >= lo)) & (~has_hi | (lv <= hi))
        steps = np.maximum(reqs["steps"], 1)[:, None]
        fit_lo = np.where(has_lo, curve.fit(np.maximum(lv - lo, 0) / steps), 1.0)
        fit_hi = np.where(has_hi, curve.fit(np.maximum(hi - lv, 0) / steps), 1.0)
        fit = np.where(has_lo & has_hi & (lo == hi), 1.0, np.minimum(fit_lo, fit_hi))
        return np.where(ok, fit, 0.0), ok

    def margin(self, reqs: Arrays, robots: Arrays) -> AnyFloatArray:
        lv = robots["level"][None, :]
        lo, hi = reqs["lo"][:, None], reqs["hi"][:, None]
        steps = np.maximum(reqs["steps"], 1)[:, None]
        side_lo = np.where(lo >= 0, (lv - lo) / steps, np.inf)
        side_hi = np.where(hi >= 0, (hi - lv) / steps, np.inf)
        out = np.maximum(np.minimum(side_lo, side_hi), -1.0)
        return np.where(lv >= 0, out, -1.0)

    def describe(self, req: OrdinalRequirement) -> str:
        if req.min is not None and req.max is not None:
            return f"= {req.levels[req.min]}" if req.min == req.max else f"{req.levels[req.min]} … {req.levels[req.max]}"
        if req.min is not None:
            return f"≥ {req.levels[req.min]}"
        assert req.max is not None, "an ordinal requirement has min or max"
        return f"≤ {req.levels[req.max]}"

    def explain(self, req: OrdinalRequirement, value: Any) -> dict[str, Any]:
        """``margin`` in levels (negative below ``min`` or above ``max``)."""
        if value is None:
            return {"value": None, "value_text": "(not stated)", "margin": None}
        margins = []
        if req.min is not None:
            margins.append(value - req.min)
        if req.max is not None:
            margins.append(req.max - value)
        return {"value": req.levels[value], "value_text": req.levels[value], "margin": min(margins)}

    def best(self, req: OrdinalRequirement, values: Sequence[Any]) -> str:
        stated = [v for v in values if v is not None]
        if not stated:
            return f"no robot states {req.attribute}"
        if req.min is not None and max(stated) < req.min:
            return f"the best robot has {req.levels[max(stated)]}"
        return f"the lowest robot has {req.levels[min(stated)]}"
