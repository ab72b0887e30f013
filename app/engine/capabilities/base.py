"""The parts every capability kind shares: the registry, the base classes, the common requirement options.

A *kind* is a :class:`CapabilityKind` subclass registered with :func:`register` under its
``name`` (the ``kind`` of an attribute declaration). One kind owns, for its attributes:

* the **declaration** (``attribute``, a pydantic model whose ``kind`` is the name);
* **parsing** a capability value (:meth:`~CapabilityKind.capability`) and a requirement
  (:meth:`~CapabilityKind.requirement`), raising ``ValueError`` with a message that names the
  problem (the schema adds the field and the robot or task);
* **evaluating** requirements as numpy blocks (:meth:`~CapabilityKind.arrays`,
  :meth:`~CapabilityKind.evaluate`): fit in [0, 1] and pass, shape (requirements, robots);
* the **margin** (:meth:`~CapabilityKind.margin`): signed and normalised, ≥ 0 when the
  requirement passes (the headroom), < 0 when it fails, −1 when it misses wholly (or the
  robot does not state the attribute); failures are compared across kinds by it;
* **describing** it in words: the requirement (``≥ 400 kg``), one cell's value and margin
  (the explanation of a cell), what the best robot has, and how the dashboard's forms enter it.

A requirement is a frozen dataclass deriving from :class:`Requirement`; each kind names its
class in ``requirement_type``, so :func:`kind_of` finds the kind of any parsed requirement.
Kinds the rules cannot judge (``judged = False``: free text) keep their requirements as
:class:`~app.engine.capabilities.text.UndeterminedRequirement` for the LLM stage; they only
parse and describe.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Generic, Protocol, TypeVar

import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from ..arrays import AnyFloatArray, BoolArray

Arrays = dict[str, npt.NDArray[Any]]
"""Named arrays of one block: per requirement (first axis: requirements) or per robot (first axis: robots)."""

BARE = "_bare"
"""The key under which :func:`common_options` keeps a requirement given as a bare value."""

COMMON_KEYS = ("hard", "weight")
"""Options every requirement may add: ``hard`` (default true) and ``weight`` (> 0, default 1)."""


class AttributeBase(BaseModel):
    """An attribute declaration: its ``kind`` (a registered kind's name) and a description."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str
    description: str = ""


class Requirement:
    """A parsed requirement on ``attribute``: ``hard`` (a failure makes the cell infeasible) and ``weight``.

    Kinds derive frozen dataclasses from it with their own fields (bounds, sets…).
    """

    attribute: str
    hard: bool
    weight: float


class Curve(Protocol):
    """The fit of a passed requirement as a function of its relative headroom (the rules' ``MarginCurve``);
    ``over_start``: the headroom from which over-qualification costs."""

    @property
    def over_start(self) -> float: ...

    def fit(self, h: AnyFloatArray) -> AnyFloatArray: ...


class Control(BaseModel):
    """One control of the dashboard's forms: the requirement key it fills (none: the whole value),
    its label, the kind of input and, for a choice, the options."""

    key: str | None = Field(description="The requirement key this control fills; null: the value itself.")
    label: str
    input: str = Field(description="quantity (a number or '2.5 m'), level (one of options), names (comma-separated), "
                       "boolean (yes/no) or text.")
    placeholder: str = ""
    options: list[str] | None = Field(None, description="level: the choices, lowest first.")


class KindForm(BaseModel):
    """How a form enters a capability value and a requirement of one attribute."""

    judged: bool = Field(description="Whether the rules judge it (false: the LLM stage does; no hard/weight).")
    bare_key: str | None = Field(description="The requirement key a bare value means (`500` is `{\"min\": 500}`).")
    value: Control = Field(description="The control of a robot's capability value.")
    requirement: list[Control] = Field(description="The controls of a task's requirement, one per key.")


def fmt(x: float, unit: str | None) -> str:
    """A number in 6 significant digits with its unit: ``400 kg``, ``2.5``."""
    text = f"{x:.6g}"
    return f"{text} {unit}" if unit else text


def common_options(raw: Any) -> tuple[dict[str, Any], bool, float]:
    """``raw`` as a body without ``hard``/``weight`` (a bare value under :data:`BARE`), with those two.

    Raises ValueError if ``hard`` is not a boolean or ``weight`` not a number > 0.
    """
    body = dict(raw) if isinstance(raw, Mapping) else {BARE: raw}
    hard = body.pop("hard", True)
    weight = body.pop("weight", 1.0)
    if not isinstance(hard, bool):
        raise ValueError(f"'hard' must be true or false, got {hard!r}")
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight > 0:
        raise ValueError(f"'weight' must be a number > 0, got {weight!r}")
    return body, hard, float(weight)


def names(values: Any, what: str) -> frozenset[str]:
    """A name or a list of names as a frozenset of stripped lower-case names; ValueError otherwise."""
    if isinstance(values, str):
        values = [values]
    if not isinstance(values, (list, tuple)) or not all(isinstance(v, str) and v.strip() for v in values):
        raise ValueError(f"{what} must be a list of names")
    return frozenset(v.strip().lower() for v in values)


A = TypeVar("A", bound=AttributeBase)
R = TypeVar("R", bound=Requirement)


class CapabilityKind(Generic[A, R]):
    """One kind of attribute, generic in its declaration ``A`` and its requirement ``R``.
    Subclasses set the class variables and implement the methods; :func:`register` makes
    the one instance the registry holds."""

    name: ClassVar[str]
    attribute: ClassVar[type[AttributeBase]]
    requirement_type: ClassVar[type[Requirement]]
    requirement_keys: ClassVar[tuple[str, ...]] = ()
    bare_key: ClassVar[str | None] = None
    judged: ClassVar[bool] = True

    # ---- the declaration

    def bind(self, name: str, spec: A) -> A:
        """The declaration of attribute ``name`` as the vocabulary holds it (e.g. the unit from the name)."""
        return spec

    def info(self, spec: A) -> dict[str, Any]:
        """The kind's fields of the attribute's public description (``unit``, ``levels``…)."""
        return {}

    def hint(self, spec: A) -> str:
        """What a value of this attribute looks like, in words (``number, in kg, ≥ 0``)."""
        raise NotImplementedError

    def form(self, spec: A) -> KindForm:
        """The controls of the dashboard's forms for this attribute."""
        raise NotImplementedError

    # ---- parsing

    def capability(self, spec: A, value: Any) -> Any:
        """The normalised capability value (what the rules compare); ValueError naming the problem."""
        raise NotImplementedError

    def requirement(self, name: str, spec: A, raw: Any) -> R:
        """Parse requirement ``raw`` on attribute ``name``: the common options, a bare value as
        ``bare_key``, only ``requirement_keys``, at least one of them; then :meth:`parse`."""
        body, hard, weight = common_options(raw)
        if BARE in body:
            assert self.bare_key is not None, f"the {self.name} kind takes no bare value"
            body[self.bare_key] = body.pop(BARE)
        unknown = sorted(set(body) - set(self.requirement_keys))
        if unknown:
            expected = ", ".join(sorted((*self.requirement_keys, *COMMON_KEYS)))
            raise ValueError(f"unknown key {', '.join(map(repr, unknown))} for a {self.name} requirement (expected {expected})")
        if not body:
            raise ValueError(f"a {self.name} requirement needs one of {', '.join(sorted(self.requirement_keys))}")
        return self.parse(name, spec, body, hard, weight)

    def parse(self, name: str, spec: A, body: dict[str, Any], hard: bool, weight: float) -> R:
        """The requirement from its keys (already checked to be among ``requirement_keys``)."""
        raise NotImplementedError

    # ---- evaluating (numpy blocks: every requirement on one attribute × every robot)

    def arrays(self, reqs: Sequence[R], values: Sequence[Any]) -> tuple[Arrays, Arrays]:
        """The requirements' arrays (first axis: ``reqs``) and the robots' (first axis: ``values``,
        the robots' normalised values, None where not stated)."""
        raise NotImplementedError

    def evaluate(self, reqs: Arrays, robots: Arrays, curve: Curve) -> tuple[AnyFloatArray, BoolArray]:
        """Fit in [0, 1] (0 where failing) and pass, both of shape (requirements, robots)."""
        raise NotImplementedError

    def margin(self, reqs: Arrays, robots: Arrays) -> AnyFloatArray:
        """The signed normalised margin, shape (requirements, robots): ≥ 0 passes, −1 misses wholly."""
        raise NotImplementedError

    # ---- describing

    def describe(self, req: R) -> str:
        """The requirement in words: ``≥ 400 kg``, ``flat … uneven``, ``all of {welder}``."""
        raise NotImplementedError

    def explain(self, req: R, value: Any) -> dict[str, Any]:
        """One robot's ``value`` against ``req`` for a cell's explanation: ``value``, ``value_text``,
        ``margin`` in the kind's own terms (kg, levels, missing names) and the kind's details."""
        raise NotImplementedError

    def best(self, req: R, values: Sequence[Any]) -> str:
        """What the best of the robots with ``values`` has, when none meets ``req`` (``the strongest robot has 500 kg``)."""
        raise NotImplementedError


KINDS: dict[str, CapabilityKind[Any, Any]] = {}
"""Every capability kind by name, in registration order."""

_BY_REQUIREMENT: dict[type[Requirement], CapabilityKind[Any, Any]] = {}

K = TypeVar("K", bound=type[CapabilityKind[Any, Any]])


def register(cls: K) -> K:
    """Register a capability kind (a class decorator); its ``attribute`` must declare ``kind: Literal[name]``."""
    declared = cls.attribute.model_fields["kind"].default
    if declared != cls.name:
        raise TypeError(f"{cls.__name__}: the attribute's kind {declared!r} is not the kind's name {cls.name!r}")
    if cls.name in KINDS:
        raise TypeError(f"kind {cls.name!r} is registered twice")
    kind = cls()
    KINDS[cls.name] = kind
    _BY_REQUIREMENT[cls.requirement_type] = kind
    return cls


def kind_of(req: Requirement) -> CapabilityKind[Any, Any]:
    """The kind of a parsed requirement."""
    return _BY_REQUIREMENT[type(req)]


def widget(key: str | None, label: str, input: str, placeholder: str = "", options: Sequence[str] | None = None) -> Control:
    """A :class:`Control` (shorthand for the kinds' forms)."""
    return Control(key=key, label=label, input=input, placeholder=placeholder,
                   options=list(options) if options is not None else None)
