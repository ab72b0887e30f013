"""Local search on a schedule: move and swap tasks between robots, re-sequence, keep the fit.

:func:`improve` lowers a schedule's makespan (then the sum of its tasks' end times) by
first-improvement descent over three neighbourhoods, each aimed at the **critical chain** of
the current timing (the tasks whose times set the makespan, found by walking back from the
last task through whatever made each one start when it did: its dependency, its robot's
previous task, or the previous work on its cell):

* **move** a chain task to another robot that can do it, at the position of its sequence
  nearest in time (and the positions either side);
* **swap** a chain task with a task of another robot near it in time, when each robot can do
  the other's task;
* **re-sequence**: move a chain task one place earlier or later in its robot's sequence.

A move is kept when the schedule stays feasible (no cycle of waits), its total suitability
stays ≥ ``floor``, and (makespan, Σ ends) decreases. The search stops at a local optimum or
after ``max_evals`` evaluations (each O(m log n), :func:`~.timing.evaluate`), so it is
deterministic; ``deadline`` (a ``time.perf_counter()`` value) stops it early on a slow
machine, the only source of run-to-run difference. Neighbourhoods of this kind are the
standard improvement step of vehicle-routing and parallel-machine heuristics (relocate /
exchange / or-opt; e.g. Vidal et al., "Heuristics for multi-attribute vehicle routing
problems", EJOR 231(1), 2013).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from .problem import ScheduleProblem
from .timing import Sequences, Timing, evaluate

MOVE_ROBOTS = 8  # robots tried per chain task, the nearest in time first


def critical_chain(problem: ScheduleProblem, seqs: Sequences, timing: Timing) -> list[int]:
    """The tasks that set the makespan, the last one first (see the module docstring)."""
    if not problem.m or not timing.feasible:
        return []
    p = problem
    pos_of = {j: (i, k) for i, seq in enumerate(seqs) for k, j in enumerate(seq)}
    ends_at = {(int(p.cells[j]), int(timing.end[j])): j for j in range(p.m)}
    j = int(np.argmax(timing.end))
    chain, seen = [], set()
    while j not in seen:
        seen.add(j)
        chain.append(j)
        s = int(timing.start[j])
        if s == 0:
            break
        if timing.release[j] == s and p.deps[j]:
            j = next(d for d in p.deps[j] if timing.end[d] == s)
            continue
        i, k = pos_of[j]
        if timing.arrival[j] == s:
            if k == 0:
                break
            j = seqs[i][k - 1]
            continue
        prev = ends_at.get((int(p.cells[j]), s - 1))  # the cell was busy until s − 1
        if prev is None:
            prev = seqs[i][k - 1] if k else None
        if prev is None:
            break
        j = prev
    return chain


def _moved(seqs: Sequences, src: int, k: int, dst: int, pos: int) -> Sequences:
    out = [list(s) for s in seqs]
    j = out[src].pop(k)
    out[dst].insert(min(pos, len(out[dst])), j)
    return tuple(tuple(s) for s in out)


def _swapped(seqs: Sequences, a: int, ka: int, b: int, kb: int) -> Sequences:
    out = [list(s) for s in seqs]
    out[a][ka], out[b][kb] = out[b][kb], out[a][ka]
    return tuple(tuple(s) for s in out)


def _position_at(seq: tuple[int, ...], timing: Timing, t: int) -> int:
    """The index in ``seq`` before the first task that starts after ``t``."""
    for k, j in enumerate(seq):
        if timing.start[j] > t:
            return k
    return len(seq)


def _neighbours(problem: ScheduleProblem, seqs: Sequences, timing: Timing, chain: list[int]) -> Iterator[Sequences]:
    p = problem
    pos_of = {j: (i, k) for i, seq in enumerate(seqs) for k, j in enumerate(seq)}
    for j in chain:
        a, ka = pos_of[j]
        t = int(timing.start[j])
        others = [r for r in np.nonzero(p.capable[:, j])[0].tolist() if r != a]
        others.sort(key=lambda r: (abs(int(timing.finish[r]) - t) if not seqs[r] else
                                   min(abs(int(timing.start[x]) - t) for x in seqs[r]), r))
        for r in others[:MOVE_ROBOTS]:
            base = _position_at(seqs[r], timing, t)
            for pos in dict.fromkeys((base, base - 1, base + 1)):
                if 0 <= pos <= len(seqs[r]):
                    yield _moved(seqs, a, ka, r, pos)
        for r in others[:MOVE_ROBOTS]:
            near = sorted(range(len(seqs[r])), key=lambda kb: (abs(int(timing.start[seqs[r][kb]]) - t), kb))[:2]
            for kb in near:
                if p.capable[a, seqs[r][kb]]:
                    yield _swapped(seqs, a, ka, r, kb)
        for pos in (ka - 1, ka + 1):
            if 0 <= pos < len(seqs[a]):
                yield _moved(seqs, a, ka, a, pos)


def _total(problem: ScheduleProblem, seqs: Sequences) -> float:
    return float(sum(problem.score[i, j] for i, seq in enumerate(seqs) for j in seq))


def improve(problem: ScheduleProblem, seqs: Sequences, *, floor: float = 0.0, max_evals: int = 2000,
            deadline: float | None = None) -> tuple[Sequences, Timing, int]:
    """The improved schedule, its timing and the evaluations used (see the module docstring).
    ``seqs`` itself must be feasible; ``floor``: the least total suitability a kept move may
    leave."""
    timing = evaluate(problem, seqs)
    if not timing.feasible:
        raise ValueError("improve: the schedule to improve cannot be carried out (its waits form a cycle)")
    best_key = (timing.makespan, timing.flow)
    evals = 0
    improved = True
    while improved and evals < max_evals:
        improved = False
        chain = critical_chain(problem, seqs, timing)
        for cand in _neighbours(problem, seqs, timing, chain):
            if evals >= max_evals or (deadline is not None and time.perf_counter() > deadline):
                return seqs, timing, evals
            if floor > 0 and _total(problem, cand) < floor - 1e-9:
                continue
            if problem.first and not problem.keeps_first(cand):
                continue
            evals += 1
            t2 = evaluate(problem, cand)
            if not t2.feasible:
                continue
            key = (t2.makespan, t2.flow)
            if key < best_key:
                seqs, timing, best_key = cand, t2, key
                improved = True
                break
    return seqs, timing, evals


__all__ = ["critical_chain", "improve"]
