"""The ``set`` kind: a set of names (tools, sensors, certifications).

**Declaration** ``{"kind": "set", "values": [...]}``: ``values``, if given, is the closed list
of allowed names. **A capability** is a list of names (or one name), compared without case.
**A requirement** is ``{"all_of": […], "any_of": […], "none_of": […]}``; a bare list means
``all_of``; a name both required and excluded is refused.

**Judging.** A robot passes when it has every name of ``all_of``, at least one of
``any_of`` (if given) and none of ``none_of``; a passed requirement has fit 1 (no notion of
headroom). A robot that does not state the attribute has the empty set. **Margin**: 0 when
it passes, else −(missing + excluded present + 1 if no ``any_of``) ÷ (``|all_of|`` +
``|none_of|`` + 1 if ``any_of``): −1 when it has none of what is asked.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ..arrays import AnyFloatArray, BoolArray, FloatArray
from .base import Arrays, AttributeBase, CapabilityKind, Curve, KindForm, Requirement, names, register, widget

KEYS = ("all_of", "any_of", "none_of")


class SetAttribute(AttributeBase):
    """A set of names (tools, sensors, certifications). ``values``, if given, is closed."""

    kind: Literal["set"] = "set"
    values: list[str] | None = None


@dataclass(frozen=True)
class SetRequirement(Requirement):
    attribute: str
    all_of: frozenset[str] = frozenset()
    any_of: frozenset[str] = frozenset()
    none_of: frozenset[str] = frozenset()
    hard: bool = True
    weight: float = 1.0


def _closed(spec: SetAttribute, given: frozenset[str]) -> str | None:
    """The names of ``given`` outside the declared values, as a message, or None."""
    if spec.values is None:
        return None
    unknown = sorted(given - {v.lower() for v in spec.values})
    return f"{', '.join(unknown)} not among the declared values {spec.values}" if unknown else None


@register
class SetKind(CapabilityKind[SetAttribute, SetRequirement]):
    name = "set"
    attribute = SetAttribute
    requirement_type = SetRequirement
    requirement_keys = KEYS
    bare_key = "all_of"

    def info(self, spec: SetAttribute) -> dict[str, Any]:
        return {"values": list(spec.values) if spec.values is not None else None}

    def hint(self, spec: SetAttribute) -> str:
        return f"names among {', '.join(spec.values)}" if spec.values else "names, comma-separated"

    def form(self, spec: SetAttribute) -> KindForm:
        return KindForm(judged=True, bare_key=self.bare_key, value=widget(None, "Names", "names", "gripper, welder"),
                        requirement=[widget(key, key.replace("_", " ").capitalize(), "names", "a, b") for key in KEYS])

    def capability(self, spec: SetAttribute, value: Any) -> frozenset[str]:
        """A frozenset of lower-case names."""
        given = names(value, "a set capability")
        problem = _closed(spec, given)
        if problem:
            raise ValueError(problem)
        return given

    def parse(self, name: str, spec: SetAttribute, body: dict[str, Any], hard: bool, weight: float) -> SetRequirement:
        sets = {k: names(v, k) for k, v in body.items()}
        for key, given in sets.items():
            problem = _closed(spec, given)
            if problem:
                raise ValueError(f"{key}: {problem}")
        clash = (sets.get("all_of", frozenset()) | sets.get("any_of", frozenset())) & sets.get("none_of", frozenset())
        if clash:
            raise ValueError(f"{', '.join(sorted(clash))} both required and excluded")
        return SetRequirement(name, hard=hard, weight=weight, **sets)

    def arrays(self, reqs: Sequence[SetRequirement], values: Sequence[Any]) -> tuple[Arrays, Arrays]:
        """Item matrices (requirements, U) of the names the requirements use and membership (robots, U)."""
        items: dict[str, int] = {}
        for r in reqs:
            for key in KEYS:
                for item in sorted(getattr(r, key)):
                    items.setdefault(item, len(items))
        width = max(len(items), 1)
        mats = {key: np.zeros((len(reqs), width), dtype=bool) for key in KEYS}
        for k, r in enumerate(reqs):
            for key in mats:
                mats[key][k, [items[x] for x in getattr(r, key)]] = True
        member = np.zeros((len(values), width), dtype=bool)
        for i, v in enumerate(values):
            if v:
                member[i, [items[x] for x in v if x in items]] = True
        return mats, {"member": member}

    @staticmethod
    def _misses(reqs: Arrays, robots: Arrays) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], BoolArray]:
        """Per (requirement, robot): names of all_of missing, names of none_of present, any_of unmet.

        One boolean pass per item (no BLAS: the item count is small and threaded matrix
        products stall on a busy machine).
        """
        member, all_of, any_of, none_of = robots["member"], reqs["all_of"], reqs["any_of"], reqs["none_of"]
        k, n = all_of.shape[0], member.shape[0]
        missing = np.zeros((k, n), dtype=np.int32)
        excluded = np.zeros((k, n), dtype=np.int32)
        hit_any = np.zeros((k, n), dtype=bool)
        for u in range(member.shape[1]):
            has = member[:, u][None, :]
            for rows, out, value in ((all_of[:, u], missing, ~has), (none_of[:, u], excluded, has)):
                if rows.any():
                    out[rows] += value
            if any_of[:, u].any():
                hit_any[any_of[:, u]] |= has
        wants_any = np.asarray(any_of.any(axis=1))
        unmet_any: BoolArray = wants_any[:, None] & ~hit_any
        return missing, excluded, unmet_any

    def evaluate(self, reqs: Arrays, robots: Arrays, curve: Curve) -> tuple[AnyFloatArray, BoolArray]:
        missing, excluded, unmet_any = self._misses(reqs, robots)
        ok = (missing == 0) & (excluded == 0) & ~unmet_any
        return ok.astype(np.float32), ok

    def margin(self, reqs: Arrays, robots: Arrays) -> AnyFloatArray:
        missing, excluded, unmet_any = self._misses(reqs, robots)
        asked = reqs["all_of"].sum(axis=1) + reqs["none_of"].sum(axis=1) + reqs["any_of"].any(axis=1)
        share: FloatArray = (missing + excluded + unmet_any) / np.maximum(asked, 1)[:, None]
        return -share

    def describe(self, req: SetRequirement) -> str:
        parts = []
        for key in KEYS:
            items = getattr(req, key)
            if items:
                parts.append(f"{key.replace('_', ' ')} {{{', '.join(sorted(items))}}}")
        return "; ".join(parts)

    def explain(self, req: SetRequirement, value: Any) -> dict[str, Any]:
        """``margin``: −(names missing + names excluded but present + 1 if none of ``any_of``), with the names."""
        have = value or frozenset()
        missing = sorted(req.all_of - have)
        excluded = sorted(req.none_of & have)
        any_missing = bool(req.any_of) and not (req.any_of & have)
        out: dict[str, Any] = {"value": sorted(have), "value_text": "{" + ", ".join(sorted(have)) + "}",
                               "margin": -(len(missing) + len(excluded) + int(any_missing))}
        if missing:
            out["missing"] = missing
        if excluded:
            out["excluded_present"] = excluded
        if any_missing:
            out["missing_any_of"] = sorted(req.any_of)
        return out

    def best(self, req: SetRequirement, values: Sequence[Any]) -> str:
        stated = [v for v in values if v is not None]
        have: frozenset[str] = frozenset().union(*stated) if stated else frozenset()
        parts = []
        if req.all_of - have:
            parts.append(f"no robot has {', '.join(sorted(req.all_of - have))}")
        if req.any_of and not req.any_of & have:
            parts.append(f"no robot has any of {', '.join(sorted(req.any_of))}")
        return "; ".join(parts) or "no robot combines them"
