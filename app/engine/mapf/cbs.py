"""Optimal Conflict-Based Search with the improvements that make it practical.

CBS (Sharon, Stern, Felner, Sturtevant, "Conflict-based search for optimal
multi-agent pathfinding", AIJ 219, 2015): a best-first search over a constraint
tree. Each node holds one path per agent, each optimal under that agent's
constraints; its cost ``g`` is the sum of costs. Expanding a node picks a conflict
between two paths and makes two children, each adding one constraint that one side
of the conflict must obey; only the constrained agent(s) are re-planned. The first
node without conflicts taken from the open list is optimal.

Improvements, each switchable in :class:`CbsOptions`:

``prioritize``  ICBS conflict prioritisation (Boyarski et al., IJCAI 2015): classify
                conflicts with MDDs and split on a cardinal one first (both children
                cost more), then semi-cardinal, then non-cardinal, after target
                conflicts and before kind (corridor, rectangle, plain) and time
                (:mod:`.selection`).
``bypass``      ICBS bypassing: when a child of a non-cardinal split has the parent's
                cost and fewer conflicting pairs, the parent adopts its paths instead
                of branching.
``heuristic``   admissible ``h`` for the open list, computed when a node is first
                popped (then re-queued if ``f`` grew): ``cg`` — minimum vertex cover
                of the cardinal-conflict graph (Felner et al., ICAPS 2018); ``dg`` — of
                the pairwise dependency graph (merged MDDs); ``wdg`` — minimum weighted
                vertex cover, weights from two-agent CBS runs (Li, Felner, Boyarski,
                Ma, Koenig, IJCAI 2019), memoised per pair of constraint sets;
                children inherit ``max(0, f_parent − g_child)`` (path-max) until popped.
``target_reasoning``  split target conflicts with length constraints (Li et al., AIJ 2021).
``corridor_reasoning`` split a head-on meeting in a corridor once, with range constraints
                at its entrances (:mod:`.corridor`; Li et al., ICAPS 2020).
``rectangle_reasoning`` on grids, split a semi- or non-cardinal vertex conflict of two
                agents crossing a rectangle with barrier constraints (:mod:`.rectangle`,
                RM; Li et al., AAAI 2019).
``conflict_avoidance`` low-level tie-breaking towards fewer conflicts (CAT).
``disjoint_splitting`` split a vertex or edge conflict into "agent ``p`` is there and
                every other agent is not" | "``p`` is not there" (Li, Harabor, Stuckey,
                Felner, Ma, Koenig, ICAPS 2019), ``p`` the side whose MDD is a singleton
                there; the low level honours positive constraints as landmarks.
``mdd_replan``  when a child's agent can keep its cost, find its new path inside the
                parent's MDD minus the new constraint by dynamic programming (same
                objective as the low level, fewest conflicts) and keep the pruned
                MDD for the child; fall back to the low level when the cost must rise.
``selection``   the conflict selection rule by name (:mod:`.selection`; default
                ``target-first``).

Open list order: ``f = g + h``, then fewer conflicting pairs, then smaller ``h``,
then generation order. The loop, the root and the children are those of
:class:`~.highlevel.ConflictSearch` (shared with ECBS); this module is CBS's policy.
Node limit, time limit and cancellation are polled in the loop and inside the low
level; the lower bound reported on a stop is the smallest ``f`` left in the open
list. The search is written against :class:`~.environment.Environment` only.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from heapq import heappop, heappush
from typing import Any

from .avoidance import ConflictAvoidance
from .conflicts import EDGE_CONFLICT, TARGET_CONFLICT, VERTEX_CONFLICT, Conflict
from .constraints import EDGE, LENGTH_LE, NO_LIMIT, POSITIVE, RANGE, VERTEX, Constraint, ConstraintTable
from .corridor import corridor_conflict
from .environment import Environment, SubEnvironment
from .heuristics import vertex_cover, weighted_vertex_cover
from .highlevel import ConflictSearch, Planned, RootPaths
from .lowlevel import Budget, SearchStopped
from .mdd import Mdd, MddConstraint
from .selection import DEFAULT_RULE, RULES
from .tree import (
    CARDINAL,
    NON_CARDINAL,
    PRIORITY_NAMES,
    SEMI_CARDINAL,
    Node,
    branches,
    cardinal_sides,
    changed_agents,
    classify,
    constraints_for,
)

HEURISTICS = ("none", "cg", "dg", "wdg")
PairMemo = dict[tuple[str, int, int, frozenset[Constraint], frozenset[Constraint]], int]
"""The WDG memo: ``(heuristic, a1, a2, a1's constraints, a2's constraints)`` → the pair's weight (-1: no joint solution)."""
RECTANGLE_PRIORITY = {2: CARDINAL, 1: SEMI_CARDINAL, 0: NON_CARDINAL}


@dataclass(frozen=True)
class CbsOptions:
    """The switchable improvements (all on by default; see the module doc)."""

    prioritize: bool = True
    bypass: bool = True
    heuristic: str = "wdg"
    target_reasoning: bool = True
    corridor_reasoning: bool = True
    rectangle_reasoning: bool = True
    conflict_avoidance: bool = True
    mdd_replan: bool = True
    disjoint_splitting: bool = False
    pair_node_limit: int = 10
    selection: str = DEFAULT_RULE

    @classmethod
    def parse(cls, options: CbsOptions | Mapping[str, Any] | None) -> CbsOptions:
        """From a mapping (e.g. JSON); unknown keys and wrong types raise ``ValueError`` naming them."""
        if options is None:
            return cls()
        if isinstance(options, CbsOptions):
            return options
        if not isinstance(options, Mapping):
            raise ValueError("options: expected a mapping of option name to value")
        known = {f.name: f for f in fields(cls)}
        values: dict[str, Any] = {}
        for key, value in options.items():
            if key not in known:
                raise ValueError(f"options.{key}: unknown option (known: {', '.join(known)})")
            if key == "heuristic":
                if value not in HEURISTICS:
                    raise ValueError(f"options.heuristic: must be one of {', '.join(HEURISTICS)}, not {value!r}")
            elif key == "selection":
                if value not in RULES:
                    raise ValueError(f"options.selection: must be one of {', '.join(RULES)}, not {value!r}")
            elif key == "pair_node_limit":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"options.pair_node_limit: must be a whole number ≥ 1, not {value!r}")
            elif not isinstance(value, bool):
                raise ValueError(f"options.{key}: must be true or false, not {value!r}")
            values[key] = value
        return cls(**values)

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class CBS(ConflictSearch):
    """One optimal search over ``env``; call :meth:`search` once."""

    algo = "cbs"

    def __init__(
        self,
        env: Environment,
        options: CbsOptions | None = None,
        *,
        budget: Budget | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None,
        node_limit: int | None = None,
        progress_every_s: float = 0.5,
        memo: PairMemo | None = None,
        root: RootPaths | None = None,
        incremental_cat: bool = True,
    ):
        self.o = options or CbsOptions()
        super().__init__(env, conflict_avoidance=self.o.conflict_avoidance, bypass=self.o.bypass, budget=budget,
                         progress=progress, node_limit=node_limit, progress_every_s=progress_every_s, root=root,
                         incremental_cat=incremental_cat)
        self.rule = RULES[self.o.selection]
        self.memo: PairMemo = memo if memo is not None else {}
        self.open: list[tuple[int, int, int, int, Node]] = []  # (f, conflicting pairs, h, serial, node)
        self.lower = 0
        self.counts.update({"mdds_built": 0, "mdd_replans": 0, "pair_searches": 0, "pair_memo_hits": 0,
                            "dependency_checks": 0, "disjoint_splits": 0})
        self.split_class = {name: 0 for name in PRIORITY_NAMES.values()}
        self.seconds.update({"mdd": 0.0, "heuristic": 0.0, "corridor": 0.0, "rectangle": 0.0})
        self.root_g = 0
        self.root_h = 0

    # ------------------------------------------------------------------ policy

    def _after_root(self, root: Node) -> None:
        self.root_g = self.lower = root.g

    def _push(self, node: Node, renew: bool = True) -> None:
        if renew:
            self.serial += 1
            node.serial = self.serial
            self.counts["high_level_generated"] += 1
        heappush(self.open, (node.g + node.h, node.npairs, node.h, node.serial, node))

    def _bound(self) -> int | None:
        if not self.open:
            return None
        return max(self.lower, self.open[0][0])

    def _pop(self) -> Node:
        f, _, _, _, node = heappop(self.open)
        if f > self.lower:
            self.lower = f
        return node

    def _ready(self, node: Node) -> bool:
        """The heuristic is computed when a node is first popped; a node whose ``f`` grew is re-queued."""
        if node.h_done:
            return True
        h = self._heuristic(node)
        node.h_done = True
        if h is None:  # a pair of agents has no joint solution here
            return False
        if h > node.h:
            node.h = h
            self._push(node, renew=False)
            return False
        return True

    def _solved_bound(self, node: Node, lower: int) -> int:
        return node.g

    def _stopped_bound(self, interrupted: Node | None) -> int:
        if interrupted is not None:
            self._push(interrupted, renew=False)
        return max(self.lower, self.open[0][0]) if self.open else self.lower

    def _infeasible_bound(self) -> int:
        return self.lower

    def _open_size(self) -> int:
        return len(self.open)

    def _prepare_split(self, node: Node) -> None:
        self._classify(node)

    def _branches(self, node: Node, conflict: Conflict) -> list[tuple[Constraint, ...]]:
        positive = self._positive_agent(node, conflict) if self.o.disjoint_splitting else None
        if positive is not None:
            self.counts["disjoint_splits"] += 1
        self.split_class[PRIORITY_NAMES[node.prio.get(conflict, NON_CARDINAL)]] += 1
        return branches(conflict, self.o.target_reasoning, positive)

    def _adoptable(self, node: Node, conflict: Conflict, child: Node) -> bool:
        """ICBS bypass: a child of a non-cardinal split with the parent's cost and fewer conflicting pairs."""
        return node.prio.get(conflict, NON_CARDINAL) != CARDINAL and child.g == node.g and child.npairs < node.npairs

    def _adopt(self, node: Node, child: Node) -> None:
        node.paths, node.occ = child.paths, child.occ
        node.conflicts, node.npairs = child.conflicts, child.npairs
        node.prio = dict(child.prio)

    def _positive_agent(self, node: Node, conflict: Conflict) -> int | None:
        """Disjoint splitting: the agent of a vertex or edge conflict that gets the positive
        constraint: the side whose MDD is a singleton there (the one that needs the cell),
        else the one with the narrower MDD level, else ``a1``."""
        kind, a1, a2, t = conflict.kind, conflict.a1, conflict.a2, conflict.t
        if kind not in (VERTEX_CONFLICT, EDGE_CONFLICT):
            return None
        c1, c2 = cardinal_sides(conflict, lambda a: self._mdd(node, a))
        if c1 != c2:
            return a1 if c1 else a2
        if not c1:
            w1, w2 = len(self._mdd(node, a1).cells_at(t)), len(self._mdd(node, a2).cells_at(t))
            if w2 < w1:
                return a2
        return a1

    def _replan(self, parent: Node, child: Node, agent: int, table: ConstraintTable,
                cat: ConflictAvoidance | None) -> Planned | None:
        """Inside the parent's MDD when the agent can keep its cost (``mdd_replan``), else the low level."""
        mdd = parent.mdds.get(agent) if self.o.mdd_replan else None
        spec = self._mdd_constraint(child.new, agent) if mdd is not None else None
        if mdd is not None and spec is not None:
            t0 = time.perf_counter()
            out = self.env.replan_in_mdd(mdd, table, cat, **spec)
            self.seconds["mdd"] += time.perf_counter() - t0
            if out is not None:
                self.counts["mdd_replans"] += 1
                child.mdds[agent] = out[2]
                return out[0], len(out[0]) - 1
        return self._plan(agent, table, cat)

    def _finish_child(self, parent: Node, child: Node, replan: list[int]) -> None:
        """Priorities of the kept conflicts, the MDDs still exact, the WDG weights, path-max ``h``."""
        gone = set(replan)
        child.prio = {c: p for c, p in parent.prio.items() if c.a1 not in gone and c.a2 not in gone}
        constraint = child.new[0]
        if constraint.kind == LENGTH_LE:
            # everyone else is kept off the cell from t on: MDDs through it are no longer exact
            cell, t_from = constraint.cell, constraint.t
            stale = gone | {b for b, m in parent.mdds.items()
                            if b != constraint.agent and any(cell in m.levels[t] for t in range(t_from, m.cost + 1))}
        elif constraint.kind == POSITIVE:
            stale = gone | self._positive_stale(constraint, parent.mdds)
        else:
            stale = gone | set(changed_agents(constraint, self.n))
        reused = child.mdds
        child.mdds = {a: m for a, m in parent.mdds.items() if a not in stale}
        child.mdds.update(reused)
        child.pair_w = {p: w for p, w in parent.pair_w.items() if p[0] not in stale and p[1] not in stale}
        child.h = max(0, parent.g + parent.h - child.g)

    @staticmethod
    def _positive_stale(constraint: Constraint, mdds: dict[int, Mdd]) -> set[int]:
        """The agents whose MDD a positive constraint cuts: the pinned agent unless it is a
        singleton there; anyone else whose MDD holds the banned cells or the reverse move."""
        p, v, u, t = constraint.agent, constraint.cell, constraint.cell2, constraint.t
        out: set[int] = set()
        for b, m in mdds.items():
            if u < 0:
                if b == p:
                    hit = m.single_at(t) != v
                else:
                    hit = v in m.cells_at(t)
            elif b == p:
                hit = m.single_at(t - 1) != v or m.single_at(t) != u
            else:
                before, now = m.cells_at(t - 1), m.cells_at(t)
                hit = v in before or u in now or (u in before and v in now)
            if hit:
                out.add(b)
        return out

    @staticmethod
    def _mdd_constraint(new: tuple[Constraint, ...], agent: int) -> MddConstraint | None:
        """How the child's constraints cut ``agent``'s MDD, or None when its cost must rise."""
        if len(new) > 1:  # a rectangle barrier: vertex constraints on one agent
            if all(c.kind == VERTEX and c.agent == agent for c in new):
                return {"vertices": [(c.cell, c.t) for c in new]}
            return None
        kind, a, v, u, t = new[0]
        if kind == VERTEX and a == agent:
            return {"vertex": (v, t)}
        if kind == EDGE and a == agent:
            return {"edge": (v, u, t)}
        if kind == LENGTH_LE and a != agent:
            return {"closed_from": (v, t)}
        if kind == RANGE and a == agent:
            return {"closed_range": (v, u, t)}
        if kind == POSITIVE and a != agent:
            if u < 0:
                return {"vertex": (v, t)}
            return {"vertices": [(v, t - 1), (u, t)], "edge": (u, v, t)}
        return None

    # ------------------------------------------------------------------ conflicts

    def _mdd(self, node: Node, agent: int) -> Mdd:
        m = node.mdds.get(agent)
        if m is None:
            t0 = time.perf_counter()
            table = self.env.table(agent, constraints_for(node, agent))
            m = self.env.mdd(agent, table, len(node.paths[agent]) - 1)
            node.mdds[agent] = m
            self.counts["mdds_built"] += 1
            self.seconds["mdd"] += time.perf_counter() - t0
        return m

    def _classify(self, node: Node) -> None:
        """Give every conflict of ``node`` its priority, then keep the best one per pair."""
        if not self.o.prioritize and self.o.heuristic == "none" and not self.o.corridor_reasoning:
            return
        todo = [c for c in node.conflicts if c not in node.prio]
        if not todo:
            return
        tables: dict[int, ConstraintTable] = {}

        def table_of(a: int) -> ConstraintTable:
            if a not in tables:
                tables[a] = self.env.table(a, constraints_for(node, a))
            return tables[a]

        travel = self._travel_time
        for c in todo:
            prio = classify(c, lambda a: self._mdd(node, a))
            node.prio[c] = prio
            if self.o.corridor_reasoning and c.kind != TARGET_CONFLICT:
                t0 = time.perf_counter()
                cc = corridor_conflict(c, node.paths, self.env.degree, table_of, travel)
                self.seconds["corridor"] += time.perf_counter() - t0
                if cc is not None:
                    node.conflicts[node.conflicts.index(c)] = cc
                    del node.prio[c]
                    node.prio[cc] = prio
                    continue
            if self.o.rectangle_reasoning and c.kind == VERTEX_CONFLICT and prio != CARDINAL:
                t0 = time.perf_counter()
                rc = self.env.rectangle(node.paths, c.a1, c.a2, c.cell, c.t, self._mdd(node, c.a1), self._mdd(node, c.a2))
                self.seconds["rectangle"] += time.perf_counter() - t0
                if rc is not None:
                    node.conflicts[node.conflicts.index(c)] = rc
                    del node.prio[c]
                    node.prio[rc] = RECTANGLE_PRIORITY[rc.cardinality]
        best: dict[tuple[int, int], Conflict] = {}
        key = self.rule
        for c in node.conflicts:
            pair = c.pair
            other = best.get(pair)
            if other is None or key(c, node.prio[c]) < key(other, node.prio[other]):
                best[pair] = c
        node.conflicts = list(best.values())
        node.prio = {c: node.prio[c] for c in node.conflicts}

    def _travel_time(self, agent: int, target: int, table: ConstraintTable, blocked: tuple[int, int] | None = None,
                     upper: int = NO_LIMIT) -> int:
        return self.env.travel_time(agent, target, table, blocked=blocked, upper=upper, budget=self.budget)

    def _choose(self, node: Node) -> Conflict:
        key = self.rule
        if self.o.prioritize:
            return min(node.conflicts, key=lambda c: key(c, node.prio.get(c, NON_CARDINAL)))
        return min(node.conflicts, key=lambda c: key(c, NON_CARDINAL))

    # ------------------------------------------------------------------ heuristics

    def _heuristic(self, node: Node) -> int | None:
        kind = self.o.heuristic
        if kind == "none" or not node.conflicts:
            return 0
        self._classify(node)
        t0 = time.perf_counter()
        try:
            if kind == "cg":
                edges = {c.pair for c in node.conflicts if node.prio.get(c) == CARDINAL}
                h = vertex_cover(edges)
            else:
                weights: dict[tuple[int, int], int] = {}
                for c in node.conflicts:
                    pair = c.pair
                    if pair in weights:
                        continue
                    w = node.pair_w.get(pair)
                    if w is None:
                        w = self._pair_weight(node, pair, node.prio.get(c) == CARDINAL)
                        if w is None:
                            return None
                        node.pair_w[pair] = w
                    weights[pair] = w
                h = weighted_vertex_cover(weights)
        finally:
            self.seconds["heuristic"] += time.perf_counter() - t0
        if node.parent is None:
            self.root_h = h
        return h

    def _pair_weight(self, node: Node, pair: tuple[int, int], cardinal: bool) -> int | None:
        """DG: 1 if dependent else 0. WDG: the two agents' extra cost when solved together."""
        a1, a2 = pair
        cons1, cons2 = constraints_for(node, a1), constraints_for(node, a2)
        relaxed = False
        if self.o.disjoint_splitting:
            # other agents' positive constraints are left out of the two-agent problem: fewer
            # constraints give a lower (still admissible) weight and keep the memo hitting
            n1, n2 = len(cons1), len(cons2)
            cons1 = [c for c in cons1 if c.kind != POSITIVE or c.agent in pair]
            cons2 = [c for c in cons2 if c.kind != POSITIVE or c.agent in pair]
            relaxed = len(cons1) != n1 or len(cons2) != n2
        key = (self.o.heuristic, a1, a2, frozenset(cons1), frozenset(cons2))
        memo = self.memo.get(key)
        if memo is not None:
            self.counts["pair_memo_hits"] += 1
            return memo if memo >= 0 else None
        if not cardinal:
            self.counts["dependency_checks"] += 1
            cardinal = self.env.dependent(self._mdd(node, a1), self._mdd(node, a2))
        w: int | None
        if not cardinal:
            w = 0
        elif self.o.heuristic == "dg":
            w = 1
        else:
            w = self._solve_pair(node, a1, a2, cons1 + cons2, relaxed)
        self.memo[key] = -1 if w is None else w
        return w

    def _solve_pair(self, node: Node, a1: int, a2: int, base: list[Constraint], relaxed: bool = False) -> int | None:
        """Extra cost of the optimal joint solution of two agents under their constraints
        (``relaxed``: under fewer constraints than the node's, so the node's paths need not be
        optimal there and the two-agent search plans its own root)."""
        self.counts["pair_searches"] += 1
        sub_env = SubEnvironment(self.env, [a1, a2], list(dict.fromkeys(base)))
        sub = CBS(
            sub_env,
            CbsOptions(prioritize=self.o.prioritize, bypass=False, heuristic="cg",
                       target_reasoning=self.o.target_reasoning, corridor_reasoning=self.o.corridor_reasoning,
                       rectangle_reasoning=self.o.rectangle_reasoning,
                       conflict_avoidance=self.o.conflict_avoidance, mdd_replan=self.o.mdd_replan,
                       disjoint_splitting=self.o.disjoint_splitting, selection=self.o.selection),
            budget=self.budget,
            root=None if relaxed else RootPaths([node.paths[a1], node.paths[a2]],
                                                [len(node.paths[a1]) - 1, len(node.paths[a2]) - 1], [1.0, 1.0]),
            node_limit=self.o.pair_node_limit,
            incremental_cat=self.cat is None or self.cat.incremental,
        )
        out = sub.search()
        self.ll[0] += sub.ll[0]
        self.counts["low_level_searches"] += sub.counts["low_level_searches"]
        self.counts["mdds_built"] += sub.counts["mdds_built"]
        base_cost = len(node.paths[a1]) + len(node.paths[a2]) - 2
        if out.status == "infeasible":
            return None
        if out.status == "solved":
            assert out.cost is not None  # a solved outcome has its cost
            return max(1, out.cost - base_cost)
        if out.stopped_by != "node_limit":
            raise SearchStopped(out.stopped_by or "time_limit")
        return max(1, out.lower_bound - base_cost)

    # ------------------------------------------------------------------ results

    def stats(self) -> dict[str, Any]:
        return {
            **super().stats(),
            "root_sum_of_costs": self.root_g,
            "root_h": self.root_h,
            "heuristic": self.o.heuristic,
            "split_priority": dict(self.split_class),
            "options": self.o.to_json(),
        }
