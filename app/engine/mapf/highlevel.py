"""The high-level loop shared by CBS and ECBS: one search over a constraint tree.

Conflict-based search (Sharon, Stern, Felner, Sturtevant, AIJ 219, 2015) and its
bounded-suboptimal variant ECBS (Barer, Sharon, Stern, Felner, SoCS 2014) differ
only in *policy*: how nodes are ordered and which node is expanded next
(:meth:`ConflictSearch._bound`, :meth:`~ConflictSearch._pop`), which lower bound
stands (:meth:`~ConflictSearch._stopped_bound`), how a conflict is chosen, when a
child is adopted instead of branching (bypass), and what a child carries besides
its paths. The loop, the root, the child construction (re-plan only the agents the
new constraint touches, keep everything else by reference, update the conflicts of
the re-planned agents only) and the limits are here, once.

*Limits.* The budget (deadline, cancellation) is polled in the loop and inside every
low-level search; ``node_limit`` counts expansions. A stop returns the best proven
lower bound, counting the node whose expansion was interrupted.

*Root paths* (:class:`RootPaths`) may be shared by several searches on one problem:
an agent's root path found by an earlier search (optimal, or within a weight no
larger than this search's) is reused, so a fallback from CBS to ECBS does not
re-plan the root, and a search stopped while building its root leaves the paths it
found for the next one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .avoidance import AvoidanceTable, ConflictAvoidance
from .conflicts import CONFLICT_NAMES, Conflict, all_conflicts, set_row
from .constraints import Constraint, ConstraintTable
from .environment import Environment
from .lowlevel import Budget, SearchStopped
from .tree import Node, agents_to_replan, constraints_for

Planned = tuple[tuple[int, ...], int]  # (path, lower bound on the agent's cost)


@dataclass
class SearchOutcome:
    """What a high-level search found: ``status`` is ``solved``, ``timeout`` or ``infeasible``."""

    status: str
    paths: list[tuple[int, ...]] | None
    cost: int | None
    lower_bound: int
    stopped_by: str | None = None
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class RootPaths:
    """Each agent's root path (no constraints but its hold), with the lower bound on its cost
    and the weight it was found with (1.0: optimal); ``None`` where not planned yet."""

    paths: list[tuple[int, ...] | None]
    lbs: list[int]
    weights: list[float]

    @classmethod
    def empty(cls, n: int) -> RootPaths:
        return cls([None] * n, [0] * n, [0.0] * n)

    def usable(self, agent: int, w: float) -> bool:
        """Whether the stored path of ``agent`` is within weight ``w`` of optimal."""
        return self.paths[agent] is not None and self.weights[agent] <= w + 1e-12


class ConflictSearch:
    """One search over ``env``; call :meth:`search` once. Subclasses set the policy."""

    algo = ""
    w: float | None = None  # None: optimal low level (A*); else the focal weight

    def __init__(
        self,
        env: Environment,
        *,
        conflict_avoidance: bool = True,
        bypass: bool = True,
        budget: Budget | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None,
        node_limit: int | None = None,
        progress_every_s: float = 0.5,
        root: RootPaths | None = None,
        incremental_cat: bool = True,
    ):
        self.env = env
        self.conflict_avoidance = conflict_avoidance
        self.bypass = bypass
        self.budget = budget or Budget()
        self.progress = progress
        self.progress_every_s = progress_every_s
        self.node_limit = node_limit
        self.root = root
        self.n = env.num_agents
        self.cat: AvoidanceTable | None = env.avoidance(incremental=incremental_cat) if conflict_avoidance else None
        self.serial = 0
        self.ll = [0]
        self.counts: dict[str, int] = {"high_level_expanded": 0, "high_level_generated": 0, "low_level_searches": 0,
                                       "bypasses": 0}
        self.split_kind = {name: 0 for name in CONFLICT_NAMES.values()}
        self.seconds: dict[str, float] = {"low_level": 0.0, "conflicts": 0.0}
        self.started = 0.0
        self._popped: Node | None = None

    # ------------------------------------------------------------------ policy (subclasses)

    def _push(self, node: Node) -> None:
        raise NotImplementedError

    def _bound(self) -> int | None:
        """The current lower bound on the optimum, or None when nothing is left to expand."""
        raise NotImplementedError

    def _pop(self) -> Node | None:
        """The next node to look at (None: a stale entry, try again)."""
        raise NotImplementedError

    def _ready(self, node: Node) -> bool:
        """Whether ``node`` (with conflicts) is to be expanded now; False: it was re-queued or dropped."""
        return True

    def _solved_bound(self, node: Node, lower: int) -> int:
        """The lower bound reported with a solution found in ``node``."""
        return lower

    def _stopped_bound(self, interrupted: Node | None) -> int:
        """The lower bound reported when a limit stopped the search."""
        raise NotImplementedError

    def _infeasible_bound(self) -> int:
        raise NotImplementedError

    def _choose(self, node: Node) -> Conflict:
        raise NotImplementedError

    def _branches(self, node: Node, conflict: Conflict) -> list[tuple[Constraint, ...]]:
        raise NotImplementedError

    def _adoptable(self, node: Node, conflict: Conflict, child: Node) -> bool:
        """Bypass: whether ``node`` takes ``child``'s paths instead of branching on ``conflict``."""
        return False

    def _adopt(self, node: Node, child: Node) -> None:
        node.paths, node.occ, node.g = child.paths, child.occ, child.g
        node.set_conflicts(child.conflicts)

    def _replan(self, parent: Node, child: Node, agent: int, table: ConstraintTable,
                cat: ConflictAvoidance | None) -> Planned | None:
        """``agent``'s new path in ``child`` and the lower bound on its cost, or None."""
        return self._plan(agent, table, cat)

    def _finish_child(self, parent: Node, child: Node, replan: list[int]) -> None:
        """What a child carries besides paths and conflicts (CBS: priorities, MDDs, h)."""

    def _prepare_split(self, node: Node) -> None:
        """Work before a conflict is chosen (CBS: classification)."""

    def _after_root(self, root: Node) -> None:
        """Bookkeeping once the root exists."""

    # ------------------------------------------------------------------ the loop

    def search(self) -> SearchOutcome:
        self.started = time.perf_counter()
        try:
            root = self._root()
        except SearchStopped as stop:
            return self._outcome("timeout", None, stop.reason, 0)
        if root is None:
            return self._outcome("infeasible", None, None, 0)
        self._after_root(root)
        self._push(root)
        last_progress = self.started
        try:
            while True:
                self.budget.check()
                lower = self._bound()
                if lower is None:
                    return self._outcome("infeasible", None, None, self._infeasible_bound())
                if self.node_limit is not None and self.counts["high_level_expanded"] >= self.node_limit:
                    return self._outcome("timeout", None, "node_limit", lower)
                if self.progress is not None:
                    now = time.perf_counter()
                    if now - last_progress >= self.progress_every_s:
                        last_progress = now
                        self.progress(self._progress_report(lower))
                node = self._pop()
                if node is None:
                    continue
                if not node.conflicts:
                    return self._outcome("solved", node, None, self._solved_bound(node, lower))
                self._popped = node
                if not self._ready(node):
                    self._popped = None
                    continue
                self.counts["high_level_expanded"] += 1
                solved = self._expand(node)
                self._popped = None
                if solved is not None:
                    return self._outcome("solved", solved, None, self._solved_bound(solved, lower))
        except SearchStopped as stop:
            return self._outcome("timeout", None, stop.reason, self._stopped_bound(self._popped))

    def _plan(self, agent: int, table: ConstraintTable, cat: ConflictAvoidance | None) -> Planned | None:
        t0 = time.perf_counter()
        self.counts["low_level_searches"] += 1
        try:
            out = self.env.search(agent, table, cat, self.w, budget=self.budget, counter=self.ll)
        finally:
            self.seconds["low_level"] += time.perf_counter() - t0
        return None if out is None else (out[0], out[2])

    def _root(self) -> Node | None:
        """One path per agent, each planned alone (no constraints) with the CAT of those before it."""
        env, n, cat = self.env, self.n, self.cat
        root = self.root if self.root is not None else RootPaths.empty(n)
        weight = 1.0 if self.w is None else self.w
        paths: list[tuple[int, ...]] = []
        lbs: list[int] = []
        for a in range(n):
            if root.usable(a, weight):
                path, lb = root.paths[a], root.lbs[a]
                assert path is not None
            else:
                table = env.table(a, ())
                if cat is not None and a:
                    with cat.avoiding(a) as view:
                        res = self._plan(a, table, view)
                else:
                    res = self._plan(a, table, None)
                if res is None:
                    return None
                path, lb = res
                root.paths[a], root.lbs[a], root.weights[a] = path, lb, weight
            paths.append(path)
            lbs.append(lb)
            if cat is not None:
                cat.set_row(a, path)
        t0 = time.perf_counter()
        node = Node(None, (), paths, env.occupancy(paths), lbs=lbs)
        node.set_conflicts(all_conflicts(node.occ, [len(p) for p in paths]))
        self.seconds["conflicts"] += time.perf_counter() - t0
        return node

    def _expand(self, node: Node) -> Node | None:
        """Split ``node`` on its chosen conflict (bypassing where allowed); a solved node is returned."""
        while True:
            if not node.conflicts:
                return node
            self._prepare_split(node)
            conflict = self._choose(node)
            if self.cat is not None:
                self.cat.sync(node.paths)
            children = [self._child(node, cons) for cons in self._branches(node, conflict)]
            self.split_kind[CONFLICT_NAMES[conflict.kind]] += 1
            if self.bypass:
                adopted = next((c for c in children if c is not None and self._adoptable(node, conflict, c)), None)
                if adopted is not None:
                    self.counts["bypasses"] += 1
                    self._adopt(node, adopted)
                    continue
            for child in children:
                if child is not None:
                    self._push(child)
            return None

    def _child(self, parent: Node, new: tuple[Constraint, ...]) -> Node | None:
        """The child of ``parent`` with constraints ``new``: only the agents they touch are re-planned."""
        env, cat = self.env, self.cat
        replan = agents_to_replan(new[0], parent.occ)
        paths = list(parent.paths)
        lbs = list(parent.lbs)
        occ = parent.occ
        child = Node(parent, new, paths, occ, parent.g, lbs)
        try:
            for a in replan:
                table = env.table(a, constraints_for(child, a))
                if cat is not None:
                    with cat.avoiding(a) as view:
                        res = self._replan(parent, child, a, table, view)
                else:
                    res = self._replan(parent, child, a, table, None)
                if res is None:
                    return None
                paths[a] = res[0]
                lbs[a] = max(lbs[a], res[1])
                occ = set_row(occ, a, res[0])
                if cat is not None:
                    cat.set_row(a, res[0])  # the next re-planned agent avoids this path
        finally:
            if cat is not None:
                cat.sync(parent.paths)
        child.occ = occ
        child.lbs = lbs
        child.g = parent.g + sum(len(paths[a]) - len(parent.paths[a]) for a in replan)
        t0 = time.perf_counter()
        gone = set(replan)
        kept = [c for c in parent.conflicts if c.a1 not in gone and c.a2 not in gone]
        lengths = [len(p) for p in paths]
        for k, a in enumerate(replan):
            kept += env.conflicts_of(occ, lengths, a, skip=replan[:k])
        child.set_conflicts(kept)
        self.seconds["conflicts"] += time.perf_counter() - t0
        self._finish_child(parent, child, replan)
        return child

    # ------------------------------------------------------------------ results

    def _progress_report(self, lower: int) -> dict[str, Any]:
        return {
            "algo": self.algo,
            "nodes_expanded": self.counts["high_level_expanded"],
            "nodes_generated": self.counts["high_level_generated"],
            "open": self._open_size(),
            "lower_bound": lower,
            "elapsed_s": round(time.perf_counter() - self.started, 3),
        }

    def _open_size(self) -> int:
        raise NotImplementedError

    def stats(self) -> dict[str, Any]:
        return {
            **self.counts,
            "low_level_expanded": self.ll[0],
            "conflicts_split": dict(self.split_kind),
            "seconds": {k: round(v, 4) for k, v in self.seconds.items()},
        }

    def _outcome(self, status: str, node: Node | None, stopped_by: str | None, lower: int) -> SearchOutcome:
        paths = list(node.paths) if node is not None else None
        cost = node.g if node is not None else None
        return SearchOutcome(status, paths, cost, lower, stopped_by, self.stats())
