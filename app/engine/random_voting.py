"""Baseline: voting over *random* candidate assignments (the original authors' scheme).

Their code drew random complete assignments, let the voters rate them and took the
voting winner; infeasible pairs in the winner were silently dropped. With U[0, 1]
suitability and 20 % infeasible pairs it reached only 0.45–0.59 of the optimal total
(measured on their code: ``../shared/notes/voting.md``). This module reproduces the scheme
with our six methods, so the benchmark and the evaluation can show it beside the engine's
strong candidates.

One round draws ``candidates`` random assignments (:func:`app.engine.allocation.random_candidates`,
feasible or not), rates them with the same ballots as :func:`app.engine.assignment.assign`
(idle robots ``idle_rating``, left-out tasks 0, an infeasible pair 0), picks the method's
winner, drops its infeasible pairs (counting them) and removes the assigned tasks. Rounds
repeat while tasks remain, up to ``max_rounds``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .allocation import Candidate, random_candidates
from .arrays import FloatArray
from .voting import METHODS, VotingParams, hybrid, run_methods


@dataclass
class RandomVotingResult:
    method: str
    pairs: list[tuple[int, int, int]] = field(default_factory=list)  # (round, robot, task), feasible only
    infeasible_pairs: int = 0  # pairs of the winners that were infeasible (dropped)
    rounds_with_infeasible: int = 0
    rounds: int = 0

    def total(self, scores: FloatArray) -> float:
        return float(sum(scores[i, j] for _, i, j in self.pairs))


def vote_over_random_candidates(scores: FloatArray, *, method: str = "hybrid", candidates: int = 20, seed: int = 0,
                                max_rounds: int = 1, idle_rating: float = 0.5,
                                params: VotingParams = VotingParams()) -> RandomVotingResult:
    """The original authors' scheme on a (robots × tasks) matrix; 0 marks an infeasible pair.

    ``method`` is ``"hybrid"`` or one of the six. Deterministic in ``seed``. Raises
    ValueError for an unknown method, ``candidates`` < 1 or ``max_rounds`` < 1.
    """
    if method != "hybrid" and method not in METHODS:
        raise ValueError(f"method: unknown {method!r} (expected hybrid or one of {', '.join(METHODS)})")
    if candidates < 1:
        raise ValueError(f"candidates must be ≥ 1, got {candidates}")
    if max_rounds < 1:
        raise ValueError(f"max_rounds must be ≥ 1, got {max_rounds}")
    S = np.asarray(scores, dtype=np.float64)
    n, m = S.shape
    rng = np.random.default_rng(seed)
    result = RandomVotingResult(method)
    left = np.arange(m)
    for r in range(max_rounds):
        if len(left) == 0 or n == 0:
            break
        sub = S[:, left]
        cands = [Candidate(k, t, ["random"], 0.0, 0.0, 0.0, None) for k, t in enumerate(random_candidates(n, len(left), candidates, rng))]
        ratings = np.zeros((n + len(left), len(cands)))
        totals = np.zeros(len(cands))
        for c, cand in enumerate(cands):
            rows = np.nonzero(cand.task_of >= 0)[0]
            cols = cand.task_of[rows]
            pair = sub[rows, cols]
            robot = np.full(n, idle_rating)
            robot[rows] = pair
            task = np.zeros(len(left))
            task[cols] = pair
            ratings[:n, c], ratings[n:, c] = robot, task
            totals[c] = pair.sum()
        results = run_methods(ratings, totals, params)
        winner = hybrid(results, totals).winner if method == "hybrid" else results[method].winner
        chosen = cands[winner].task_of
        rows = np.nonzero(chosen >= 0)[0]
        ok = sub[rows, chosen[rows]] > 0
        bad = int((~ok).sum())
        result.infeasible_pairs += bad
        result.rounds_with_infeasible += int(bad > 0)
        result.pairs += [(r, int(i), int(left[chosen[i]])) for i in rows[ok]]
        result.rounds += 1
        left = np.setdiff1d(left, left[chosen[rows[ok]]])
    return result
