"""Conflict selection rules: which conflict of a node the high level splits on.

A rule maps a conflict and its priority (``CARDINAL`` 0, ``SEMI_CARDINAL`` 1,
``NON_CARDINAL`` 2, from :func:`~.tree.classify`; ``NON_CARDINAL`` for all when
prioritisation is off) to a sort key; the conflict with the least key is split.
Rules are registered by name with :func:`rule`; CBS takes one by name
(``CbsOptions.selection``), ECBS uses ``earliest``.

Adding a rule is one function here (decorated with ``@rule("name")``) and its test:
``CbsOptions`` accepts every registered name, and the CLI and the API pass options
through unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

from .conflicts import CORRIDOR_CONFLICT, EDGE_CONFLICT, RECTANGLE_CONFLICT, TARGET_CONFLICT, VERTEX_CONFLICT, Conflict

SelectionRule = Callable[[Conflict, int], tuple[int, ...]]
RULES: dict[str, SelectionRule] = {}
TYPE_RANK = {TARGET_CONFLICT: 0, CORRIDOR_CONFLICT: 1, RECTANGLE_CONFLICT: 2, VERTEX_CONFLICT: 3, EDGE_CONFLICT: 3}
DEFAULT_RULE = "target-first"


def rule(name: str) -> Callable[[SelectionRule], SelectionRule]:
    """Register a selection rule under ``name``."""

    def register(fn: SelectionRule) -> SelectionRule:
        if name in RULES:
            raise ValueError(f"selection rule {name!r} is registered twice")
        RULES[name] = fn
        return fn

    return register


@rule("target-first")
def target_first(conflict: Conflict, prio: int) -> tuple[int, ...]:
    """Target conflicts first, then priority (cardinal, semi-cardinal, non-cardinal), then kind
    (corridor, rectangle, vertex/edge), then earliest, then agents.

    CBSH2-RTC orders by priority first. Putting target conflicts first halved our run
    time on the shared 40–50 agent instances (687 against 1540 expansions; docs/mapf.md):
    a target split with length constraints settles a finished agent for every other
    agent at once. Ranking all symmetry kinds above priority was 25% slower on room maps.
    """
    kind = conflict.kind
    return (0 if kind == TARGET_CONFLICT else 1, prio, TYPE_RANK[kind], conflict.t, conflict.a1, conflict.a2)


@rule("priority-first")
def priority_first(conflict: Conflict, prio: int) -> tuple[int, ...]:
    """CBSH2-RTC's order: priority, then kind (target, corridor, rectangle, vertex/edge), then earliest."""
    return (prio, TYPE_RANK[conflict.kind], conflict.t, conflict.a1, conflict.a2)


@rule("earliest")
def earliest(conflict: Conflict, prio: int) -> tuple[int, ...]:
    """The earliest conflict, target conflicts before others at the same time (ECBS; Barer et al., SoCS 2014)."""
    return (conflict.t, 0 if conflict.kind == TARGET_CONFLICT else 1, conflict.a1, conflict.a2)


def selection_key(conflict: Conflict, prio: int, name: str = DEFAULT_RULE) -> tuple[int, ...]:
    """The sort key of ``conflict`` under rule ``name``."""
    return RULES[name](conflict, prio)
