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
stays ≥ ``floor``, and (makespan, Σ ends) decreases. At a local optimum the search is iterated
(random kicks of two moves from the best schedule so far, then a new descent) until
``max_evals`` evaluations (each O(m log n), :func:`~.timing.evaluate`) are spent or
:data:`KICKS_WITHOUT_GAIN` kicks in a row gave nothing; the kicks are seeded, so it is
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
KICK_MOVES = 2  # random moves of one kick of the iterated local search
KICKS_WITHOUT_GAIN = 12  # the iterated search stops after this many kicks in a row gave nothing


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


def _allowed(problem: ScheduleProblem, cand: Sequences, floor: float) -> bool:
    if floor > 0 and _total(problem, cand) < floor - 1e-9:
        return False
    return not problem.first or problem.keeps_first(cand)


def _descend(problem: ScheduleProblem, seqs: Sequences, timing: Timing, floor: float, budget: list[int],
             deadline: float | None) -> tuple[Sequences, Timing]:
    """First-improvement descent from ``seqs`` while ``budget[0]`` evaluations remain."""
    best_key = (timing.makespan, timing.flow)
    improved = True
    while improved and budget[0] > 0:
        improved = False
        for cand in _neighbours(problem, seqs, timing, critical_chain(problem, seqs, timing)):
            if budget[0] <= 0 or (deadline is not None and time.perf_counter() > deadline):
                budget[0] = 0
                break
            if not _allowed(problem, cand, floor):
                continue
            budget[0] -= 1
            t2 = evaluate(problem, cand)
            if t2.feasible and (t2.makespan, t2.flow) < best_key:
                seqs, timing, best_key = cand, t2, (t2.makespan, t2.flow)
                improved = True
                break
    return seqs, timing


def _kick(problem: ScheduleProblem, seqs: Sequences, timing: Timing, floor: float, rng: np.random.Generator,
          moves: int) -> Sequences | None:
    """``moves`` random neighbours in a row (moves and swaps of tasks on the critical chain, each
    kept feasible and above the floor): the perturbation of the iterated local search."""
    out = seqs
    tm = timing
    for _ in range(moves):
        options = [c for c in _neighbours(problem, out, tm, critical_chain(problem, out, tm)) if _allowed(problem, c, floor)]
        rng.shuffle(options)
        for cand in options[:8]:
            t2 = evaluate(problem, cand)
            if t2.feasible:
                out, tm = cand, t2
                break
        else:
            return None
    return out


def improve(problem: ScheduleProblem, seqs: Sequences, *, floor: float = 0.0, max_evals: int = 2000,
            deadline: float | None = None, seed: int = 0) -> tuple[Sequences, Timing, int]:
    """The improved schedule, its timing and the evaluations used (see the module docstring).
    ``seqs`` itself must be feasible; ``floor``: the least total suitability a kept move may
    leave. After the first local optimum the search goes on as an *iterated* local search
    (Lourenço, Martin & Stützle, "Iterated local search", Handbook of Metaheuristics, 2003)
    while evaluations remain: it kicks the best schedule so far with two random neighbouring
    moves (seeded by ``seed``: deterministic) and descends again, keeping the better optimum."""
    timing = evaluate(problem, seqs)
    if not timing.feasible:
        raise ValueError("improve: the schedule to improve cannot be carried out (its waits form a cycle)")
    budget = [max_evals]
    best, best_t = _descend(problem, seqs, timing, floor, budget, deadline)
    rng = np.random.default_rng(seed)
    stale = 0
    while budget[0] > 0 and stale < KICKS_WITHOUT_GAIN:
        if deadline is not None and time.perf_counter() > deadline:
            break
        kicked = _kick(problem, best, best_t, floor, rng, KICK_MOVES)
        if kicked is None:
            break
        budget[0] -= KICK_MOVES
        cand, cand_t = _descend(problem, kicked, evaluate(problem, kicked), floor, budget, deadline)
        if (cand_t.makespan, cand_t.flow) < (best_t.makespan, best_t.flow):
            best, best_t, stale = cand, cand_t, 0
        else:
            stale += 1
    return best, best_t, max_evals - budget[0]


__all__ = ["critical_chain", "improve"]
