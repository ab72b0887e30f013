"""The ``boolean`` kind: a yes/no trait (anchoring, outdoor rating).

**Declaration** ``{"kind": "boolean"}``. **A capability** is ``true`` or ``false``. **A
requirement** is ``{"equals": true}`` or a bare boolean.

**Judging.** A robot passes when its value equals the required one; one that does not
state the attribute counts as ``false``. A passed requirement has fit 1. **Margin**: 0 when
it passes, −1 when it fails.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..arrays import AnyFloatArray, BoolArray
from .base import Arrays, AttributeBase, CapabilityKind, Curve, KindForm, Requirement, register, widget


class BooleanAttribute(AttributeBase):
    """A yes/no trait."""

    kind: Literal["boolean"] = "boolean"


@dataclass(frozen=True)
class BooleanRequirement(Requirement):
    attribute: str
    equals: bool = True
    hard: bool = True
    weight: float = 1.0


@register
class BooleanKind(CapabilityKind[BooleanAttribute, BooleanRequirement]):
    name = "boolean"
    attribute = BooleanAttribute
    requirement_type = BooleanRequirement
    requirement_keys = ("equals",)
    bare_key = "equals"

    def hint(self, spec: BooleanAttribute) -> str:
        return "yes or no"

    def form(self, spec: BooleanAttribute) -> KindForm:
        return KindForm(judged=True, bare_key=self.bare_key, value=widget(None, "Value", "boolean"),
                        requirement=[widget("equals", "Must be", "boolean")])

    def capability(self, spec: BooleanAttribute, value: Any) -> bool:
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {value!r}")
        return value

    def parse(self, name: str, spec: BooleanAttribute, body: dict[str, Any], hard: bool, weight: float) -> BooleanRequirement:
        equals = body["equals"]
        if not isinstance(equals, bool):
            raise ValueError(f"a boolean requirement must be true or false, got {equals!r}")
        return BooleanRequirement(name, equals, hard, weight)

    def arrays(self, reqs: Sequence[BooleanRequirement], values: Sequence[Any]) -> tuple[Arrays, Arrays]:
        equals = np.array([r.equals for r in reqs], dtype=bool)
        value = np.array([bool(v) if v is not None else False for v in values], dtype=bool)
        return {"equals": equals}, {"value": value}

    def evaluate(self, reqs: Arrays, robots: Arrays, curve: Curve) -> tuple[AnyFloatArray, BoolArray]:
        ok = reqs["equals"][:, None] == robots["value"][None, :]
        return ok.astype(np.float32), ok

    def margin(self, reqs: Arrays, robots: Arrays) -> AnyFloatArray:
        return np.where(reqs["equals"][:, None] == robots["value"][None, :], 0.0, -1.0)

    def describe(self, req: BooleanRequirement) -> str:
        return "= true" if req.equals else "= false"

    def explain(self, req: BooleanRequirement, value: Any) -> dict[str, Any]:
        """``margin`` 0 when equal, −1 otherwise."""
        have = bool(value) if value is not None else False
        return {"value": value, "value_text": "(not stated)" if value is None else str(have).lower(),
                "margin": 0 if have == req.equals else -1}

    def best(self, req: BooleanRequirement, values: Sequence[Any]) -> str:
        return f"no robot has {req.attribute} = {str(req.equals).lower()}"
