"""Capability kinds: number, ordinal, set, boolean, text — one class each, in one registry.

Every kind of attribute is a :class:`~app.engine.capabilities.base.CapabilityKind` in its
own module, registered by name in :data:`KINDS` with ``@register`` (as the voting methods
are in :mod:`app.engine.voting`). The schema (:mod:`app.engine.profiles`), the rules
(:mod:`app.engine.suitability`), the reasons of the assignment and the API's description of
a site's attributes dispatch through it; none of them names a kind. A kind's module states
its rules: what a declaration, a capability and a requirement look like, when a
requirement passes, its fit and its margin.

:data:`AttributeSpec` is the declaration of any registered kind (a pydantic union
discriminated by ``kind``); :data:`KindName` the names as a closed set. Kinds register
in the order of their modules' names.
"""

from __future__ import annotations

import functools
import operator
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field

from . import boolean, number, ordinal, sets, text
from .base import (
    KINDS,
    Arrays,
    AttributeBase,
    CapabilityKind,
    Control,
    Curve,
    KindForm,
    Requirement,
    common_options,
    fmt,
    kind_of,
    register,
)

if TYPE_CHECKING:
    AttributeSpec = AttributeBase
    KindName = str
else:
    AttributeSpec = Annotated[functools.reduce(operator.or_, (k.attribute for k in KINDS.values())), Field(discriminator="kind")]
    KindName = Literal[tuple(KINDS)]

__all__ = [
    "KINDS", "Arrays", "AttributeBase", "AttributeSpec", "CapabilityKind", "Control", "Curve", "KindForm", "KindName",
    "Requirement", "common_options", "fmt", "kind_of", "register",
    "boolean", "number", "ordinal", "sets", "text",  # the kinds' modules (importing them registers the kinds)
]
