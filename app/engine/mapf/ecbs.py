"""Enhanced CBS: bounded-suboptimal conflict-based search with focal lists at both levels.

ECBS (Barer, Sharon, Stern, Felner, "Suboptimal variants of the conflict-based
search algorithm for the multi-agent pathfinding problem", SoCS 2014). With
weight ``w ≥ 1``:

- *Low level*: focal search (:func:`~.lowlevel.focal_search`) returns a path of
  cost ≤ ``w`` × the agent's optimum that has few conflicts with the other agents'
  paths, and ``lb_a`` = the least ``f`` in its open list: a lower bound on that
  agent's optimal cost under its constraints (a child keeps the larger of its
  parent's bound and its own).
- *High level*: OPEN orders nodes by ``LB = Σ lb_a``; FOCAL holds the nodes with
  cost ``g ≤ w · min LB`` and is ordered by number of conflicts, then cost, then
  generation. The first conflict-free node taken from FOCAL has
  ``g ≤ w · min LB ≤ w · optimal``; :attr:`SearchOutcome.lower_bound` is that ``min LB``.

Conflicts are split earliest first (target conflicts before others at the same
time; the ``earliest`` rule of :mod:`.selection`) with the same constraints as CBS
(:func:`~.tree.branches`), including target reasoning. ``bypass`` adopts a child's
paths into its parent when they cost no more and have fewer conflicts (as in EECBS,
Li, Ruml, Koenig, AAAI 2021). The loop, the root and the children are those of
:class:`~.highlevel.ConflictSearch` (shared with CBS); this module is ECBS's policy.
"""

from __future__ import annotations

from collections.abc import Callable
from heapq import heappop, heappush
from typing import Any

from .conflicts import Conflict
from .constraints import Constraint
from .environment import Environment
from .highlevel import ConflictSearch, RootPaths
from .lowlevel import Budget
from .selection import RULES
from .tree import NON_CARDINAL, Node, branches


class ECBS(ConflictSearch):
    """One bounded-suboptimal search with weight ``w``; call :meth:`search` once."""

    algo = "ecbs"

    w: float  # the focal weight, always set

    def __init__(
        self,
        env: Environment,
        w: float = 1.2,
        *,
        target_reasoning: bool = True,
        conflict_avoidance: bool = True,
        bypass: bool = True,
        budget: Budget | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None,
        node_limit: int | None = None,
        progress_every_s: float = 0.5,
        root: RootPaths | None = None,
        incremental_cat: bool = True,
    ):
        if w < 1:
            raise ValueError(f"w: the suboptimality weight must be ≥ 1, not {w}")
        super().__init__(env, conflict_avoidance=conflict_avoidance, bypass=bypass, budget=budget, progress=progress,
                         node_limit=node_limit, progress_every_s=progress_every_s, root=root,
                         incremental_cat=incremental_cat)
        self.w = float(w)
        self.target_reasoning = target_reasoning
        self.rule = RULES["earliest"]
        self.open: list[tuple[int, int, Node]] = []  # (LB, serial, node)
        self.focal: list[tuple[int, int, int, Node]] = []  # (conflicts, g, serial, node)
        self.waiting: list[tuple[int, int, Node]] = []  # (g, serial, node): in OPEN, not yet in FOCAL
        self.closed: set[int] = set()
        self.threshold = -1.0
        self.root_lb = 0

    # ------------------------------------------------------------------ policy

    def _after_root(self, root: Node) -> None:
        self.root_lb = sum(root.lbs)

    def _push(self, node: Node) -> None:
        self.serial += 1
        node.serial = self.serial
        self.counts["high_level_generated"] += 1
        heappush(self.open, (sum(node.lbs), node.serial, node))
        if node.g <= self.threshold:
            heappush(self.focal, (len(node.conflicts), node.g, node.serial, node))
        else:
            heappush(self.waiting, (node.g, node.serial, node))

    def _bound(self) -> int | None:
        """Drop closed nodes from the top of OPEN; widen FOCAL to ``w · min LB``; return ``min LB``."""
        while self.open and self.open[0][1] in self.closed:
            heappop(self.open)
        if not self.open:
            return None
        lower = self.open[0][0]
        threshold = self.w * lower + 1e-9
        if threshold > self.threshold:
            self.threshold = threshold
            while self.waiting and self.waiting[0][0] <= threshold:
                g, serial, node = heappop(self.waiting)
                if serial not in self.closed:
                    heappush(self.focal, (len(node.conflicts), g, serial, node))
        return lower

    def _pop(self) -> Node | None:
        if not self.focal:  # cannot happen while g ≤ w·LB holds per node; keep OPEN's best
            _, serial, node = self.open[0]
            heappush(self.focal, (len(node.conflicts), node.g, serial, node))
        _, _, serial, node = heappop(self.focal)
        return None if serial in self.closed else node

    def _ready(self, node: Node) -> bool:
        self.closed.add(node.serial)
        return True

    def _stopped_bound(self, interrupted: Node | None) -> int:
        lbs = [lb for lb, s, _ in self.open if s not in self.closed]
        if interrupted is not None:
            lbs.append(sum(interrupted.lbs))
        return min(lbs, default=self.root_lb)

    def _infeasible_bound(self) -> int:
        return self.root_lb

    def _open_size(self) -> int:
        return len(self.open)

    def _choose(self, node: Node) -> Conflict:
        rule = self.rule
        return min(node.conflicts, key=lambda c: rule(c, NON_CARDINAL))

    def _branches(self, node: Node, conflict: Conflict) -> list[tuple[Constraint, ...]]:
        return branches(conflict, self.target_reasoning)

    def _adoptable(self, node: Node, conflict: Conflict, child: Node) -> bool:
        return child.g <= node.g and len(child.conflicts) < len(node.conflicts)

    # ------------------------------------------------------------------ results

    def stats(self) -> dict[str, Any]:
        return {
            **super().stats(),
            "root_lower_bound": self.root_lb,
            "w": self.w,
            "options": {"target_reasoning": self.target_reasoning, "conflict_avoidance": self.conflict_avoidance,
                        "bypass": self.bypass},
        }
