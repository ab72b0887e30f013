"""Candidate assignments for one round (paper, section III.D: voting chooses among them).

A *candidate* gives each robot of the round at most one task and each task at most one
robot, using feasible pairs only. All candidates of a round are *strong*:

1. They have the round's maximum number of tasks, and among those the most tasks of the
   highest priority level, then of the next level, and so on (the rule "higher priority
   first when robots are short"). Every candidate has the same number of tasks at each
   priority level as the optimum (the *signature*).
2. Their total suitability is at least ``quality_floor`` × the optimum's (default 0.99).

**The optimum** maximises, lexicographically, the signature and then the total
suitability. It is one call to scipy's ``linear_sum_assignment`` (the Jonker–Volgenant
algorithm; Crouse, IEEE TAES 2016) on the weights ``W = G · (tier + 1) + S`` for feasible
pairs and 0 for infeasible ones (a pair of weight 0 is dropped from the result), with
``tier`` the rank of the task's priority among the round's levels (0 = lowest) and
``G = 2 (K + 1)``, K = min(robots, tasks). Why this is exact: the task sets that can be
matched form a transversal matroid; with task weights ``G · (tier + 1)`` every
maximum-weight basis has the same number of tasks per level (all maximum-weight bases of
a matroid have the same sorted weights), which is the lexicographic optimum, and any
other matchable set weighs at least ``G`` less, more than the suitability part (≤ K) and
the alternatives' terms (≤ K) can make up.

**The other generators** (each candidate records which generators produced it; equal
candidates are merged):

* ``next-best``: Murty's k-best assignments (Murty, Operations Research 16(3), 1968) by the
  same weights, exact while the optimum has at most ``murty_max_pairs`` pairs; larger
  rounds use the optimum's neighbours instead: the optimum re-solved with one of its
  ``k`` lowest-scoring pairs forbidden.
* ``max-min``: the largest threshold τ such that the best matching using only pairs with
  suitability ≥ τ keeps the signature and the floor (binary search over the distinct
  scores, or over 64 of their quantiles when there are more, one assignment per step),
  i.e. the best worst pair.
* ``balance``: favours robots of types under-used by the optimum (share of the round's
  robots minus share of the optimum's pairs) and robots with less work already assigned
  in earlier rounds: ``X = ½ deficit(type) − ½ load / max load``.
* ``travel``: ``X = −distance / max distance`` (grid distance from where the robot is).
* ``priority``: ``X = S · (priority − min) / (max − min)``: the higher-priority tasks get
  the better-suited robots.
* ``perturbed-k``: ``X`` = clipped standard normal noise (seeded): robust alternatives.

An alternative with term ``X`` (|X| ≤ 1) solves ``W + λ X`` on feasible pairs for λ in a
ladder (1, 0.5, 0.25, 0.12, 0.06, 0.03; for noise ``perturbation`` × (1, ½, ¼)) and
keeps the largest λ whose matching keeps the signature and the floor.

Complexity: each step is one O(n² m) assignment; a round costs about
``k_best + 6 + 3 · 6 + 3 · perturbed`` of them at most (exact Murty: ``k_best · K``).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment
from scipy.sparse import bmat, csr_matrix, spmatrix
from scipy.sparse.csgraph import connected_components

from .arrays import BoolArray, FloatArray, IntArray

LADDER = (1.0, 0.5, 0.25, 0.12, 0.06, 0.03)
GENERATORS = ("optimal", "next-best", "max-min", "balance", "travel", "priority", "perturbed")


@dataclass(frozen=True)
class RoundProblem:
    """The data of one round: ``n`` robots × ``m`` tasks.

    ``scores`` and ``feasible`` (n, m); ``priority`` (m,) of the tasks; ``travel`` (n, m)
    grid distances or None; ``robot_group`` (n,) integer robot types; ``robot_load`` (n,)
    work already assigned in earlier rounds.
    """

    scores: FloatArray
    feasible: BoolArray
    priority: FloatArray
    travel: npt.NDArray[np.integer[Any]] | None = None
    robot_group: IntArray | None = None
    robot_load: FloatArray | None = None

    def __post_init__(self) -> None:
        n, m = np.shape(self.scores) if np.ndim(self.scores) == 2 else (-1, -1)
        if n < 0:
            raise ValueError(f"scores: expected a (robots, tasks) array, got shape {np.shape(self.scores)}")
        checks = {"feasible": (self.feasible, (n, m)), "priority": (self.priority, (m,)), "travel": (self.travel, (n, m)),
                  "robot_group": (self.robot_group, (n,)), "robot_load": (self.robot_load, (n,))}
        for name, (value, shape) in checks.items():
            if value is not None and np.shape(value) != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {np.shape(value)}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.scores.shape

    @property
    def tiers(self) -> IntArray:
        """Rank of each task's priority among the round's distinct levels, 0 = lowest."""
        return np.unique(self.priority, return_inverse=True)[1].reshape(-1)


@dataclass(frozen=True)
class CandidateOptions:
    quality_floor: float = 0.99
    k_best: int = 4
    murty_max_pairs: int = 40
    perturbed: int = 2
    perturbation: float = 0.1
    generators: tuple[str, ...] = GENERATORS
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.quality_floor <= 1:
            raise ValueError(f"quality_floor must be in (0, 1], got {self.quality_floor!r}")
        for name in ("k_best", "murty_max_pairs", "perturbed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0, got {getattr(self, name)!r}")
        if not 0 < self.perturbation <= 1:
            raise ValueError(f"perturbation must be in (0, 1], got {self.perturbation!r}")


@dataclass
class Candidate:
    """One candidate assignment: ``task_of[i]`` is robot i's task (column) or −1."""

    id: int
    task_of: IntArray
    generators: list[str]
    total: float
    quality: float
    min_score: float
    travel: float | None
    details: dict[str, float] = field(default_factory=dict)

    def pairs(self) -> list[tuple[int, int]]:
        return [(int(i), int(j)) for i, j in enumerate(self.task_of) if j >= 0]

    @property
    def key(self) -> bytes:
        return self.task_of.tobytes()


# --------------------------------------------------------------------------- matching


def max_weight_matching(weights: FloatArray) -> IntArray:
    """``task_of`` (n,) of a maximum-weight matching; weights ≤ 0 mean "no edge".

    Solved with a rectangular ``linear_sum_assignment`` per connected component of the
    bipartite graph of positive weights (components are independent, and robots of
    different kinds often form separate ones, so this is much faster than one solve on
    the whole matrix); pairs of weight ≤ 0 are dropped.
    """
    n, m = weights.shape
    task_of = np.full(n, -1, dtype=np.int64)
    if n == 0 or m == 0:
        return task_of
    edges = weights > 0
    if n * m <= _SPLIT_MIN_CELLS:
        parts = [(np.arange(n), np.arange(m))]
    else:
        graph = csr_matrix(edges)
        blocks: list[list[spmatrix[np.bool_] | None]] = [[None, graph], [graph.T, None]]
        # scipy-stubs: connected_components takes a numeric _spbase, not bmat's spmatrix of bools
        count, labels = connected_components(bmat(blocks, format="csr"), directed=False)  # type: ignore[arg-type]
        if count == 1:
            parts = [(np.arange(n), np.arange(m))]
        else:
            row_labels, col_labels = labels[:n], labels[n:]
            rows_by = _group(row_labels, count)
            cols_by = _group(col_labels, count)
            parts = [(rows_by[c], cols_by[c]) for c in range(count) if len(rows_by[c]) and len(cols_by[c])]
    for rows, cols in parts:
        whole = len(rows) == n and len(cols) == m
        sub = weights if whole else weights[np.ix_(rows, cols)]
        r, c = linear_sum_assignment(sub, maximize=True)
        keep = sub[r, c] > 0
        task_of[rows[r[keep]]] = cols[c[keep]]
    return task_of


_SPLIT_MIN_CELLS = 2500
_MAX_THRESHOLDS = 64


def _group(labels: npt.NDArray[np.integer[Any]], count: int) -> list[IntArray]:
    """Indices grouped by label (each group ascending)."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(count + 1))
    return [order[bounds[c]:bounds[c + 1]] for c in range(count)]


class _Round:
    """Shared state of one round's generators."""

    def __init__(self, problem: RoundProblem, options: CandidateOptions):
        self.p = problem
        self.o = options
        n, m = problem.shape
        self.n, self.m = n, m
        self.S = np.where(problem.feasible, problem.scores, 0.0)
        self.F = problem.feasible & (problem.scores > 0)
        self.tiers = problem.tiers if m else np.zeros(0, dtype=np.int64)
        self.levels = int(self.tiers.max()) + 1 if m else 1
        self.G = 2.0 * (min(n, m) + 1)
        self.base = np.where(self.F, self.G * (self.tiers[None, :] + 1.0), 0.0)
        self.W0 = np.where(self.F, self.base + self.S, 0.0)
        self.opt = max_weight_matching(self.W0)
        self.opt_sig = self.signature(self.opt)
        self.opt_total = self.total(self.opt)
        self.solves = 1

    def signature(self, task_of: IntArray) -> tuple[int, ...]:
        used = task_of[task_of >= 0]
        return tuple(np.bincount(self.tiers[used], minlength=self.levels).tolist())

    def total(self, task_of: IntArray) -> float:
        rows = np.nonzero(task_of >= 0)[0]
        return float(self.S[rows, task_of[rows]].sum())

    def acceptable(self, task_of: IntArray) -> bool:
        if self.signature(task_of) != self.opt_sig:
            return False
        return self.total(task_of) >= self.o.quality_floor * self.opt_total - 1e-9

    def solve(self, extra: FloatArray | None = None, mask: BoolArray | None = None) -> IntArray:
        W = self.W0 if extra is None else np.where(self.F, self.W0 + extra, 0.0)
        if mask is not None:
            W = np.where(mask, W, 0.0)
        self.solves += 1
        return max_weight_matching(W)

    def ladder(self, X: FloatArray, steps: Sequence[float]) -> IntArray | None:
        """The matching of ``W + λ X`` for the largest acceptable λ in ``steps``."""
        for lam in steps:
            task_of = self.solve(lam * X)
            if self.acceptable(task_of):
                return task_of
        return None

    # ---- generators

    def next_best(self) -> list[IntArray]:
        k = self.o.k_best
        pairs = [(i, int(j)) for i, j in enumerate(self.opt) if j >= 0]
        if k <= 0 or not pairs:
            return []
        if len(pairs) <= self.o.murty_max_pairs:
            return self._murty(k)
        S = self.S
        order = sorted(pairs, key=lambda ij: (S[ij], ij))[:k]
        found = []
        for i, j in order:
            mask = np.ones_like(self.F)
            mask[i, j] = False
            task_of = self.solve(mask=mask)
            if self.acceptable(task_of):
                found.append((self.total(task_of), task_of))
        found.sort(key=lambda t: -t[0])
        return [t for _, t in found[:k]]

    def _murty(self, k: int) -> list[IntArray]:
        """Murty's k-best matchings after the optimum (exact; stops at the signature or floor)."""
        W = self.W0

        def solve(include: tuple[tuple[int, int], ...], exclude: frozenset[tuple[int, int]]) -> tuple[float, IntArray]:
            """The best matching containing ``include`` and none of ``exclude``, and its weight."""
            Wc = W.copy()
            for i, j in exclude:
                Wc[i, j] = 0.0
            rows = np.ones(self.n, dtype=bool)
            cols = np.ones(self.m, dtype=bool)
            for i, j in include:
                rows[i] = False
                cols[j] = False
            r_idx, c_idx = np.nonzero(rows)[0], np.nonzero(cols)[0]
            sub = max_weight_matching(Wc[np.ix_(r_idx, c_idx)])
            self.solves += 1
            task_of = np.full(self.n, -1, dtype=np.int64)
            hit = sub >= 0
            task_of[r_idx[hit]] = c_idx[sub[hit]]
            for i, j in include:
                task_of[i] = j
            value = float(W[np.arange(self.n)[task_of >= 0], task_of[task_of >= 0]].sum())
            return value, task_of

        counter = 0
        heap: list[tuple[float, int, tuple[tuple[int, int], ...], frozenset[tuple[int, int]], IntArray]] = []
        root_value = float(W[np.arange(self.n)[self.opt >= 0], self.opt[self.opt >= 0]].sum())
        heapq.heappush(heap, (-root_value, counter, (), frozenset(), self.opt))
        out: list[IntArray] = []
        first = True
        while heap and len(out) < k:
            _, _, include, exclude, task_of = heapq.heappop(heap)
            if not first:
                if not self.acceptable(task_of):
                    break  # later ones weigh no more: same signature and a lower total, or a worse signature
                out.append(task_of)
            first = False
            fixed = set(include)
            free_pairs = [(i, int(j)) for i, j in enumerate(task_of) if j >= 0 and (i, int(j)) not in fixed]
            prefix = list(include)
            for pair in free_pairs:
                value, child = solve(tuple(prefix), exclude | {pair})
                counter += 1
                heapq.heappush(heap, (-value, counter, tuple(prefix), exclude | {pair}, child))
                prefix.append(pair)
        return out

    def max_min(self) -> IntArray | None:
        rows = np.nonzero(self.opt >= 0)[0]
        if len(rows) == 0:
            return None
        opt_min = float(self.S[rows, self.opt[rows]].min())
        values = np.unique(self.S[self.F & (self.S >= opt_min)])
        if len(values) > _MAX_THRESHOLDS:  # search quantiles of the scores: ≤ log2(_MAX_THRESHOLDS) solves
            values = values[np.unique(np.linspace(0, len(values) - 1, _MAX_THRESHOLDS).astype(np.int64))]
        lo, hi = 0, len(values) - 1  # values[lo] is acceptable (the optimum)
        best = None
        while lo < hi:
            mid = (lo + hi + 1) // 2
            task_of = self.solve(mask=self.S >= values[mid])
            if self.acceptable(task_of):
                lo, best = mid, task_of
            else:
                hi = mid - 1
        return best

    def balance(self) -> IntArray | None:
        p = self.p
        n = self.n
        group = p.robot_group if p.robot_group is not None else np.zeros(n, dtype=np.int64)
        load = p.robot_load if p.robot_load is not None else np.zeros(n)
        used = self.opt >= 0
        k_used = max(int(used.sum()), 1)
        _, g = np.unique(group, return_inverse=True)
        fleet_share = np.bincount(g, minlength=g.max() + 1) / max(n, 1)
        used_share = np.bincount(g[used], minlength=g.max() + 1) / k_used
        deficit = (fleet_share - used_share)[g]
        load_term = load / load.max() if load.max() > 0 else np.zeros(n)
        bonus = 0.5 * deficit - 0.5 * load_term
        if np.ptp(bonus) == 0:
            return None
        return self.ladder(np.broadcast_to(bonus[:, None], self.F.shape), LADDER)

    def travel(self) -> IntArray | None:
        D = self.p.travel
        if D is None:
            return None
        D = np.where(self.F, np.maximum(D, 0), 0).astype(np.float64)
        top = D.max() if D.size else 0.0
        if top <= 0:
            return None
        return self.ladder(-D / top, LADDER)

    def priority(self) -> IntArray | None:
        pr = np.asarray(self.p.priority, dtype=np.float64)
        if pr.size == 0 or np.ptp(pr) == 0:
            return None
        return self.ladder(self.S * ((pr - pr.min()) / np.ptp(pr))[None, :], LADDER)

    def perturbed(self, rng: np.random.Generator) -> IntArray | None:
        noise = np.clip(rng.standard_normal(self.F.shape), -1.0, 1.0)
        s = self.o.perturbation
        return self.ladder(noise, (s, s / 2, s / 4))


def optimum(problem: RoundProblem) -> IntArray:
    """``task_of`` of the round's optimum (the most tasks, higher priorities first, then the
    largest total suitability; see the module docstring): one weighted matching."""
    return _Round(problem, CandidateOptions()).opt


def generate_candidates(problem: RoundProblem, options: CandidateOptions = CandidateOptions(), *,
                        round_index: int = 0,
                        extra: Sequence[tuple[str, IntArray]] = ()) -> tuple[list[Candidate], dict[str, float]]:
    """The round's candidates, the optimum first (id 0), and statistics of the generation.

    ``extra`` adds ``(name, task_of)`` assignments made elsewhere (a baseline matcher) after
    the generated ones, merged like them but not held to the signature or the floor; each
    must use feasible pairs only, one task per robot and one robot per task. Deterministic
    for a given ``options.seed`` and ``round_index``. Raises ValueError if
    ``options.generators`` names an unknown generator or an ``extra`` assignment is invalid.
    """
    unknown = sorted(set(options.generators) - set(GENERATORS))
    if unknown:
        raise ValueError(f"generators: unknown {', '.join(unknown)} (known: {', '.join(GENERATORS)})")
    r = _Round(problem, options)
    found: list[tuple[str, IntArray]] = [("optimal", r.opt)]
    gens = set(options.generators)
    if "next-best" in gens:
        found += [("next-best", t) for t in r.next_best()]
    for name in ("max-min", "balance", "travel", "priority"):
        if name in gens:
            task_of = getattr(r, name.replace("-", "_"))()
            if task_of is not None:
                found.append((name, task_of))
    if "perturbed" in gens and options.perturbed > 0:
        rng = np.random.default_rng([options.seed, round_index])
        for k in range(options.perturbed):
            task_of = r.perturbed(rng)
            if task_of is not None:
                found.append((f"perturbed-{k + 1}", task_of))
    for name, task_of in extra:
        found.append((name, _checked_task_of(name, task_of, r.F)))
    candidates: list[Candidate] = []
    by_key: dict[bytes, Candidate] = {}
    D = problem.travel
    for name, task_of in found:
        key = task_of.tobytes()
        if key in by_key:
            by_key[key].generators.append(name)
            continue
        rows = np.nonzero(task_of >= 0)[0]
        assert np.all(r.F[rows, task_of[rows]]), "a candidate uses an infeasible pair"
        total = r.total(task_of)
        cand = Candidate(
            id=len(candidates), task_of=task_of, generators=[name], total=total,
            quality=total / r.opt_total if r.opt_total > 0 else 1.0,
            min_score=float(r.S[rows, task_of[rows]].min()) if len(rows) else 0.0,
            travel=float(np.maximum(D[rows, task_of[rows]], 0).sum()) if D is not None else None,
        )
        by_key[key] = cand
        candidates.append(cand)
    stats = {"assignments_solved": float(r.solves), "optimal_total": r.opt_total, "pairs": float(len(r.opt[r.opt >= 0]))}
    return candidates, stats


def _checked_task_of(name: str, task_of: IntArray, feasible: BoolArray) -> IntArray:
    """``task_of`` as an int64 (n,) array; ValueError naming ``name`` unless it is a matching of feasible pairs."""
    n, m = feasible.shape
    t = np.asarray(task_of)
    if t.shape != (n,) or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"{name}: expected {n} task indices (or -1), got shape {t.shape} of {t.dtype}")
    t = t.astype(np.int64)
    used = t[t >= 0]
    if (t < -1).any() or (used >= m).any():
        raise ValueError(f"{name}: task indices must be -1 or 0…{m - 1}")
    if len(np.unique(used)) != len(used):
        raise ValueError(f"{name}: a task is given to two robots")
    rows = np.nonzero(t >= 0)[0]
    if not feasible[rows, t[rows]].all():
        i = int(rows[~feasible[rows, t[rows]]][0])
        raise ValueError(f"{name}: robot {i} gets task {int(t[i])}, an infeasible pair")
    return t


def random_candidates(n: int, m: int, count: int, rng: np.random.Generator) -> list[IntArray]:
    """``count`` uniformly random complete assignments (the original authors' candidates).

    Each pairs min(n, m) robots and tasks at random (a random injective map), feasible or
    not: this is the baseline that voting over *random* candidates starts from.
    """
    out = []
    k = min(n, m)
    for _ in range(count):
        task_of = np.full(n, -1, dtype=np.int64)
        robots = rng.permutation(n)[:k]
        tasks = rng.permutation(m)[:k]
        task_of[robots] = tasks
        out.append(task_of)
    return out
