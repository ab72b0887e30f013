"""The candidate schedules of a plan: strong, different, and never below the fit of the rounds.

:func:`schedule_candidates` builds the set the vote chooses from:

1. **The reference** (always candidate 0): the optimal matcher applied epoch by epoch
   (:func:`~.dispatch.epoch_matcher`), the paper's rounds without their barriers. Its total
   suitability is the rounds mode's optimum, and every other candidate must keep at least
   ``quality_floor`` × that total (the **floor**), so choosing by time never trades fit away
   unseen.
2. **One schedule per rule** of :data:`~.dispatch.RULES` (critical path, priority, earliest
   finish, regret) and the robot-driven dispatcher's sequences: each with the smallest
   suitability weight ``fit`` of :data:`FITS` whose schedule reaches the floor; a rule that
   misses it even at the largest weight is **repaired** (:func:`repair`: tasks move to
   better-suited robots, the largest gain first, until the floor is met).
3. **Local search** (:func:`~.search.improve`) on the ``improve_best`` fastest of them, kept
   as further candidates (``"+ local search"``).

Equal schedules are merged (their generators listed together); a schedule no better than the
reference in makespan nor in total suitability is dropped (``stats.dominated``). Candidates
other than the reference are ordered by makespan, then total suitability; ids follow that order.

Budget: the local search's evaluations scale down with the number of tasks
(:func:`search_budget`), so large sites stay fast; ``deadline`` stops everything but the
reference and the first rule's schedule early (then fewer candidates are offered, and the
stats say so): a slow or busy machine still votes between the rounds' fit and a fast schedule.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .dispatch import RULES, OutOfTime, dispatcher, epoch_matcher, list_schedule
from .problem import ScheduleProblem
from .search import improve
from .timing import Sequences, Timing, evaluate

FITS = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
REFERENCE = "epoch-optimal"
LOCAL_SEARCH = "local search"


@dataclass
class ScheduleCandidate:
    """One complete schedule and its figures (estimated times, no collisions)."""

    id: int
    seqs: Sequences
    generators: list[str]
    timing: Timing
    total: float
    quality: float  # total ÷ the reference's total
    min_score: float
    fit: float | None = None

    @property
    def makespan(self) -> int:
        return self.timing.makespan

    @property
    def travel(self) -> int:
        return int(self.timing.travel.sum())

    @property
    def key(self) -> Sequences:
        return self.seqs


@dataclass
class CandidateSet:
    candidates: list[ScheduleCandidate]
    reference_total: float
    floor: float
    stats: dict[str, Any] = field(default_factory=dict)


def search_budget(m: int) -> int:
    """Evaluations of one local search for ``m`` tasks: about 2·10⁵ task-steps, 100 … 3000."""
    return int(min(3000, max(100, 200_000 // max(m, 1))))


def _total(problem: ScheduleProblem, seqs: Sequences) -> float:
    return float(sum(problem.score[i, j] for i, seq in enumerate(seqs) for j in seq))


def _min_score(problem: ScheduleProblem, seqs: Sequences) -> float:
    vals = [problem.score[i, j] for i, seq in enumerate(seqs) for j in seq]
    return float(min(vals)) if vals else 0.0


def repair(problem: ScheduleProblem, seqs: Sequences, floor: float) -> Sequences | None:
    """Move tasks to better-suited robots, the largest suitability gain first, each to the
    position of its new robot's sequence nearest in time, until the total reaches ``floor``.
    Moves that would make the schedule infeasible are skipped. None if the floor cannot be
    reached this way."""
    p = problem
    total = _total(p, seqs)
    if total >= floor - 1e-9:
        return seqs
    timing = evaluate(p, seqs)
    robot_of = timing.robot_of
    gains = []
    for j in range(p.m):
        i = int(robot_of[j])
        best = int(np.argmax(np.where(p.capable[:, j], p.score[:, j], -1.0)))
        gain = float(p.score[best, j] - p.score[i, j])
        if gain > 1e-12:
            gains.append((-gain, j, best))
    gains.sort()
    current = [list(s) for s in seqs]
    for neg, j, best in gains:
        src = next(i for i, s in enumerate(current) if j in s)
        t = int(timing.start[j])
        dst = current[best]
        pos = next((k for k, x in enumerate(dst) if timing.start[x] > t), len(dst))
        trial = [list(s) for s in current]
        trial[src].remove(j)
        trial[best].insert(pos, j)
        cand = tuple(tuple(s) for s in trial)
        if evaluate(p, cand).feasible:
            current = trial
            total -= neg
            if total >= floor - 1e-9:
                return cand
    return None


def _by_fit(problem: ScheduleProblem, rule: str, floor: float, deadline: float | None) -> tuple[Sequences, float | None]:
    """The rule's schedule with the smallest weight of :data:`FITS` that reaches the floor, or
    the repaired largest-weight one. The first two weights are tried in turn (most rules reach
    the floor there), the rest by a binary search that ``deadline`` may cut short; raises
    :class:`~.dispatch.OutOfTime` when it passes ``deadline`` while scheduling."""
    last: Sequences | None = None
    for fit in FITS[:2]:
        seqs = list_schedule(problem, rule, fit, deadline)
        if _total(problem, seqs) >= floor - 1e-9:
            return seqs, fit
    found: tuple[Sequences, float] | None = None
    lo, hi = 2, len(FITS) - 1
    while lo <= hi:
        if deadline is not None and time.perf_counter() > deadline:
            break
        mid = (lo + hi) // 2
        seqs = list_schedule(problem, rule, FITS[mid], deadline)
        if _total(problem, seqs) >= floor - 1e-9:
            found, hi = (seqs, FITS[mid]), mid - 1
        else:
            lo = mid + 1
            if mid == len(FITS) - 1:
                last = seqs
    if found is not None:
        return found
    if last is None:
        last = list_schedule(problem, rule, FITS[-1], deadline)
    fixed = repair(problem, last, floor)
    return (fixed if fixed is not None else last), None


def schedule_candidates(problem: ScheduleProblem, *, quality_floor: float = 0.99, rules: tuple[str, ...] = RULES,
                        improve_best: int = 2, deadline: float | None = None, seed: int = 0) -> CandidateSet:
    """The candidate set of ``problem`` (see the module docstring)."""
    t0 = time.perf_counter()
    stats: dict[str, Any] = {}
    ref = epoch_matcher(problem)
    ref_total = _total(problem, ref)
    floor = quality_floor * ref_total
    found: list[tuple[str, Sequences, float | None]] = [(REFERENCE, ref, None)]
    for n, rule in enumerate(rules):
        if n > 0 and deadline is not None and time.perf_counter() > deadline:
            stats["stopped"] = f"the time limit stopped the candidates before rule {rule!r}"
            break
        try:  # the first rule always (a slow machine still gets a fast schedule), the others in time
            seqs, fit = _by_fit(problem, rule, floor, deadline if n > 0 else None)
        except OutOfTime:
            stats["stopped"] = f"the time limit stopped the candidates during rule {rule!r}"
            break
        found.append((rule, seqs, fit))
    if "stopped" not in stats and deadline is not None and time.perf_counter() > deadline:
        stats["stopped"] = "the time limit stopped the candidates before the robot-driven dispatcher"
    if "stopped" not in stats:
        d = dispatcher(problem)
        fixed = repair(problem, d, floor)
        if fixed is not None:
            found.append(("earliest-finish dispatcher", fixed, None))
    seconds = {"generate": round(time.perf_counter() - t0, 4)}

    merged: dict[Sequences, ScheduleCandidate] = {}
    found = [(name, problem.pinned(seqs), fit) for name, seqs, fit in found]
    ref = problem.pinned(ref)
    for name, seqs, fit in found:
        if seqs in merged:
            merged[seqs].generators.append(name)
            continue
        timing = evaluate(problem, seqs)
        total = _total(problem, seqs)
        if not timing.feasible or (name != REFERENCE and total < floor - 1e-9):
            stats[f"rejected:{name}"] = "below the floor" if timing.feasible else "infeasible"
            continue
        merged[seqs] = ScheduleCandidate(-1, seqs, [name], timing, total, total / ref_total if ref_total else 1.0,
                                         _min_score(problem, seqs), fit)

    t1 = time.perf_counter()
    budget = search_budget(problem.m)
    evals = 0
    pool = sorted((c for c in merged.values()), key=lambda c: (c.makespan, -c.total))[:improve_best]
    for cand in pool:
        if deadline is not None and time.perf_counter() > deadline:
            break
        seqs, timing, used = improve(problem, cand.seqs, floor=floor, max_evals=budget, deadline=deadline, seed=seed)
        evals += used
        name = f"{cand.generators[0]} + {LOCAL_SEARCH}"
        if seqs in merged:
            if name not in merged[seqs].generators:
                merged[seqs].generators.append(name)
            continue
        total = _total(problem, seqs)
        merged[seqs] = ScheduleCandidate(-1, seqs, [name], timing, total, total / ref_total if ref_total else 1.0,
                                         _min_score(problem, seqs), cand.fit)
    seconds["local_search"] = round(time.perf_counter() - t1, 4)
    stats["seconds"] = seconds
    stats["local_search_evals"] = evals
    stats["local_search_budget"] = budget

    reference = merged[ref]
    rest = sorted((c for s, c in merged.items() if s != ref), key=lambda c: (c.makespan, -c.total, c.generators[0]))
    dominated = [c for c in rest if c.makespan >= reference.makespan and c.total <= reference.total]
    if dominated:  # no better than the reference on time or fit: nothing to vote for
        stats["dominated"] = [", ".join(c.generators) for c in dominated]
        gone = {id(c) for c in dominated}
        rest = [c for c in rest if id(c) not in gone]
    out = [reference, *rest]
    for k, c in enumerate(out):
        c.id = k
    return CandidateSet(out, ref_total, floor, stats)


__all__ = ["FITS", "LOCAL_SEARCH", "REFERENCE", "CandidateSet", "ScheduleCandidate", "repair", "schedule_candidates",
           "search_budget"]
