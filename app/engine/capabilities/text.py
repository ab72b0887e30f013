"""The ``text`` kind: free text the rules cannot judge (notes), and every undetermined requirement.

**Declaration** ``{"kind": "text"}``. **A capability** is a string. **A requirement** on a
text attribute is any value (with the common ``hard``/``weight`` options): it is kept as an
:class:`UndeterminedRequirement`, as is a requirement on an attribute nobody declared.
The rules do not judge them (``judged = False``): the LLM stage is asked about exactly
those components, and without an LLM the keyword fallback scores them (see
:mod:`app.engine.suitability`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from .base import AttributeBase, CapabilityKind, KindForm, Requirement, common_options, register, widget


class TextAttribute(AttributeBase):
    """Free text: never judged by the rules."""

    kind: Literal["text"] = "text"


@dataclass(frozen=True)
class UndeterminedRequirement(Requirement):
    """A requirement the rules cannot judge; ``raw`` as given, ``reason`` says why."""

    attribute: str
    raw: Any
    reason: str
    hard: bool = True
    weight: float = 1.0


def undetermined(name: str, raw: Any, reason: str) -> UndeterminedRequirement:
    """``raw`` kept for the LLM stage, with its ``hard``/``weight`` options checked."""
    _, hard, weight = common_options(raw)
    return UndeterminedRequirement(name, raw, reason, hard, weight)


@register
class TextKind(CapabilityKind[TextAttribute, UndeterminedRequirement]):
    name = "text"
    attribute = TextAttribute
    requirement_type = UndeterminedRequirement
    judged = False

    def hint(self, spec: TextAttribute) -> str:
        return "free text (judged by the LLM)"

    def form(self, spec: TextAttribute) -> KindForm:
        return KindForm(judged=False, bare_key=None, value=widget(None, "Value", "text"),
                        requirement=[widget(None, "Requirement", "text", "what is needed, in words")])

    def capability(self, spec: TextAttribute, value: Any) -> str:
        if not isinstance(value, str):
            raise ValueError(f"expected text, got {type(value).__name__}")
        return value

    def requirement(self, name: str, spec: TextAttribute, raw: Any) -> UndeterminedRequirement:
        return undetermined(name, raw, f"'{name}' is free text")

    def describe(self, req: UndeterminedRequirement) -> str:
        return repr(req.raw)

    def explain(self, req: UndeterminedRequirement, value: Any) -> dict[str, Any]:
        return {"value": value, "value_text": repr(value), "margin": None}

    def best(self, req: UndeterminedRequirement, values: Sequence[Any]) -> str:
        return ""
