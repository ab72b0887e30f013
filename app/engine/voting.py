"""The six voting methods and the hybrid decision (paper, section III.D).

**Ballots.** ``ratings`` is a (voters × candidates) array in [0, 1]; ``ratings[v, c]`` is
voter v's rating of candidate c. In an assignment round the voters are the robots and
the tasks: each rates a candidate by the suitability of the pair it is part of; a task
left out rates it 0, a robot left idle rates it ``idle_rating`` (see
:mod:`app.engine.assignment`). A voter's *ranking* is the weak order of its ratings
(equal ratings tie).

**Every method** is one function ``method(ratings, tiebreak, params) -> MethodResult``
registered by name in :data:`METHODS`. ``tiebreak`` (candidates,) is the final
tie-break key, higher first (in a round: the candidate's total suitability); after it the
lower candidate index wins (the optimum is candidate 0). A result holds the method's own
``scores``, its ``levels`` (0 = best; candidates the method itself cannot separate share a
level) and the full ``ranking`` after the tie-breaks.

**The hybrid** combines the six rankings by Borda over the methods: each method gives a
candidate one point per candidate it places on a worse level and half a point per
candidate on the same level; the most points win (same tie-breaks). ``agreement`` is the
share of the methods that rank the hybrid's winner first *or tied first* (a method that cannot
separate the winner from its own first choice agrees with it); ``kendall_w`` is Kendall's
coefficient of concordance of the six weak orders (with the tie correction), 1 when they
agree completely. ``margin`` is the gap between the top two hybrid scores, normalised
by the largest possible score (6 · (m − 1)).

**Ties are shown as ties.** A method's ``tiers`` group the candidates it cannot separate
(same level), best first, each tier in tie-break order; :func:`ranking_text` writes them as
``#0 = #1 = #2 › #5``. The tie-breaks decide the winner, never the displayed order of a tier.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .arrays import FloatArray, IntArray

DEFAULT_GRADE_BANDS = (0.2, 0.4, 0.6, 0.8, 0.9)
GRADE_NAMES = ("reject", "poor", "fair", "good", "very good", "excellent")


@dataclass(frozen=True)
class VotingParams:
    """Parameters of the methods.

    ``approval_threshold``: a voter approves a candidate it rates **≥** the threshold.
    ``budget``: what each voter spreads in cumulative voting. ``grade_bands``: lower
    bounds of the Majority Judgment grades above the lowest (a rating r gets grade
    ``#{b in bands : r ≥ b}``; default reject < 0.2 ≤ poor < 0.4 ≤ fair < 0.6 ≤ good
    < 0.8 ≤ very good < 0.9 ≤ excellent).
    """

    approval_threshold: float = 0.7
    budget: float = 100.0
    grade_bands: tuple[float, ...] = DEFAULT_GRADE_BANDS

    def __post_init__(self) -> None:
        if not 0 <= self.approval_threshold <= 1:
            raise ValueError(f"approval_threshold must be in [0, 1], got {self.approval_threshold!r}")
        if not self.budget > 0:
            raise ValueError(f"budget must be > 0, got {self.budget!r}")
        bands = self.grade_bands
        if not bands or any(not 0 < b <= 1 for b in bands) or any(a >= b for a, b in zip(bands, bands[1:])):
            raise ValueError(f"grade_bands must be strictly increasing numbers in (0, 1], got {bands!r}")


@dataclass(frozen=True)
class MethodResult:
    method: str
    scores: FloatArray  # (m,) the method's own score, higher is better
    levels: IntArray  # (m,) 0 = best; equal = the method cannot separate them
    ranking: tuple[int, ...]  # all candidates, best first, after the tie-breaks
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def winner(self) -> int:
        return self.ranking[0]

    @property
    def tiers(self) -> tuple[tuple[int, ...], ...]:
        """The candidates grouped by level, best first, each group in ranking order."""
        return tiers_of(self.levels, self.ranking)

    def ranks_first(self, candidate: int) -> bool:
        """Whether the method ranks ``candidate`` first or tied first."""
        return bool(self.levels[candidate] == self.levels[self.winner])

    def to_json(self, ids: list[int] | None = None, digits: int = 4) -> dict[str, Any]:
        """``ranking`` (ids after the tie-breaks), ``winner``, ``scores`` (by candidate index),
        ``tiers`` (ids the method cannot separate, best first), ``tied_first`` (the ids of the first
        tier) and ``ranking_text`` (``#0 = #1 › #2``), plus the method's details."""
        ids = ids if ids is not None else list(range(len(self.scores)))
        tiers = self.tiers
        out = {"ranking": [ids[c] for c in self.ranking], "winner": ids[self.winner],
               "scores": [round(float(s), digits) for s in self.scores],
               "tiers": [[ids[c] for c in tier] for tier in tiers], "tied_first": [ids[c] for c in tiers[0]],
               "ranking_text": ranking_text(tiers, ids)}
        out.update(self.details)
        return out


def tiers_of(levels: IntArray, ranking: tuple[int, ...]) -> tuple[tuple[int, ...], ...]:
    """Group ``ranking`` into runs of equal ``levels`` (the ranking orders levels best first).

    >>> tiers_of(np.array([0, 0, 1, 0]), (1, 0, 3, 2))
    ((1, 0, 3), (2,))
    """
    out: list[list[int]] = []
    last = None
    for c in ranking:
        if out and levels[c] == last:
            out[-1].append(int(c))
        else:
            out.append([int(c)])
            last = levels[c]
    return tuple(tuple(t) for t in out)


def ranking_text(tiers: tuple[tuple[int, ...], ...], ids: list[int] | None = None) -> str:
    """A weak order as text: ties with ``=``, strict preference with ``›``.

    >>> ranking_text(((0, 1, 2), (5,), (3, 4)))
    '#0 = #1 = #2 › #5 › #3 = #4'
    """

    def name(c: int) -> str:
        return f"#{c}" if ids is None else f"#{ids[c]}"

    return " › ".join(" = ".join(name(c) for c in tier) for tier in tiers)


Method = Callable[[FloatArray, FloatArray, VotingParams], MethodResult]
METHODS: dict[str, Method] = {}


def register(name: str) -> Callable[[Method], Method]:
    """Register a voting method under ``name`` (a decorator)."""

    def wrap(fn: Method) -> Method:
        METHODS[name] = fn
        return fn

    return wrap


def _order(keys: list[FloatArray], tiebreak: FloatArray) -> tuple[IntArray, tuple[int, ...]]:
    """Levels from ``keys`` (most significant first, higher better) and the ranking with the tie-breaks."""
    m = len(tiebreak)
    idx = np.arange(m)
    key_matrix = np.column_stack(keys) if keys else np.zeros((m, 0))
    # dense levels: candidates with identical keys share a level
    _, inverse = np.unique(-key_matrix, axis=0, return_inverse=True)
    levels = inverse.reshape(-1)
    ranking = np.lexsort([idx, -np.asarray(tiebreak, dtype=np.float64)] + [-k for k in reversed(keys)])
    return levels, tuple(int(c) for c in ranking)


def _check(ratings: FloatArray, tiebreak: FloatArray) -> FloatArray:
    r = np.asarray(ratings, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] == 0:
        raise ValueError(f"ratings must be a (voters, candidates) array with a candidate, got shape {r.shape}")
    if len(tiebreak) != r.shape[1]:
        raise ValueError("tiebreak must have one entry per candidate")
    if r.size and (not np.all(np.isfinite(r)) or r.min() < 0 or r.max() > 1):
        raise ValueError("ratings must be numbers in [0, 1]")
    return r


def average_ranks(values: FloatArray) -> FloatArray:
    """Ranks 1…n along the last axis, ties sharing their mean rank (``scipy.stats.rankdata``'s
    ``"average"``, without importing ``scipy.stats``, which costs a service process ~0.5–0.9 s).

    >>> average_ranks(np.array([[0.9, 0.5, 0.5], [1.0, 2.0, 3.0]])).tolist()
    [[3.0, 1.5, 1.5], [1.0, 2.0, 3.0]]
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return x.copy()
    flat = x.reshape(-1, x.shape[-1])
    n = flat.shape[1]
    order = np.argsort(flat, axis=1, kind="stable")
    ordered = np.take_along_axis(flat, order, axis=1)
    starts = np.ones(ordered.shape, dtype=bool)  # a sorted position that begins a run of equal values
    starts[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    ends = np.ones(ordered.shape, dtype=bool)
    ends[:, :-1] = starts[:, 1:]
    pos = np.broadcast_to(np.arange(n), ordered.shape)
    first = np.maximum.accumulate(np.where(starts, pos, 0), axis=1)
    last = np.minimum.accumulate(np.where(ends, pos, n - 1)[:, ::-1], axis=1)[:, ::-1]
    ranks = np.empty(ordered.shape)
    np.put_along_axis(ranks, order, (first + last) / 2.0 + 1.0, axis=1)
    return ranks.reshape(x.shape)


@register("borda")
def borda(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Borda: each voter gives a candidate one point per candidate it rates strictly lower
    and half a point per other candidate it rates equal (the symmetric treatment of ties);
    the highest total wins. Ties: ``tiebreak``, then the lower index. O(V · m log m).

    >>> borda(np.array([[0.9, 0.5, 0.5]]), np.zeros(3), VotingParams()).scores.tolist()
    [2.0, 0.5, 0.5]
    """
    r = _check(ratings, tiebreak)
    points = (average_ranks(r) - 1.0).sum(axis=0) if len(r) else np.zeros(r.shape[1])
    levels, ranking = _order([points], tiebreak)
    return MethodResult("borda", points, levels, ranking)


@register("approval")
def approval(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Approval: a voter approves every candidate it rates ≥ ``approval_threshold``; most
    approvals wins. Ties: ``tiebreak``, then the lower index. O(V · m).

    >>> approval(np.array([[0.9, 0.7, 0.2]]), np.zeros(3), VotingParams(0.7)).scores.tolist()
    [1.0, 1.0, 0.0]
    """
    r = _check(ratings, tiebreak)
    counts = (r >= params.approval_threshold).sum(axis=0).astype(np.float64)
    levels, ranking = _order([counts], tiebreak)
    return MethodResult("approval", counts, levels, ranking, {"threshold": params.approval_threshold})


def grades(ratings: FloatArray, bands: tuple[float, ...] = DEFAULT_GRADE_BANDS) -> IntArray:
    """Majority Judgment grades 0 … len(bands) of ``ratings``: ``#{b in bands : r ≥ b}``."""
    return np.searchsorted(np.asarray(bands), ratings, side="right")


def majority_value(grades_of_candidate: IntArray) -> IntArray:
    """The Balinski–Laraki majority value of one candidate's grades: the lower median,
    then the lower median of the grades left after removing one instance of it, and so on
    (a sequence as long as the number of voters)."""
    g = sorted(int(x) for x in grades_of_candidate)
    out = []
    while g:
        out.append(g.pop((len(g) - 1) // 2))
    return np.asarray(out, dtype=np.int64)


def _removal_order(n: int) -> IntArray:
    """Positions in the sorted grades taken by successive lower medians (see majority_value)."""
    pos = list(range(n))
    out = []
    while pos:
        out.append(pos.pop((len(pos) - 1) // 2))
    return np.asarray(out, dtype=np.int64)


@register("majority_judgment")
def majority_judgment(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Majority Judgment (Balinski & Laraki, PNAS 104(21), 2007). Ratings become grades by
    ``grade_bands``; a candidate's grade is its lower median grade; candidates with the same
    median are ordered by their majority values (repeatedly remove one instance of the
    median grade from each and compare the new medians), lexicographically. Candidates with
    the same grade multiset are tied; then ``tiebreak``, then the lower index.
    O(m · V log V).

    Both candidates below have median "very good"; after removing it, 0 has {reject,
    excellent} (lower median reject) and 1 has {poor, excellent} (poor), so 1 wins:

    >>> majority_judgment(np.array([[0.95, 0.95], [0.1, 0.85], [0.85, 0.3]]), np.zeros(2), VotingParams()).ranking
    (1, 0)
    """
    r = _check(ratings, tiebreak)
    g = grades(r, params.grade_bands)  # (V, m)
    m = r.shape[1]
    if len(r) == 0:
        levels, ranking = _order([np.zeros(m)], tiebreak)
        return MethodResult("majority_judgment", np.zeros(m), levels, ranking, {"median_grades": [None] * m})
    values = np.sort(g, axis=0)[_removal_order(len(r))]  # (V, m): row k = k-th element of the majority value
    medians = values[0].astype(np.float64)
    levels, ranking = _order([values[k].astype(np.float64) for k in range(len(values))], tiebreak)
    return MethodResult("majority_judgment", medians, levels, ranking,
                        {"median_grades": [GRADE_NAMES[int(x)] if len(params.grade_bands) == 5 else int(x) for x in medians]})


@register("cumulative")
def cumulative(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Cumulative voting: each voter spreads ``budget`` over the candidates in proportion to
    its ratings (a voter rating everything 0 abstains); the largest total wins. Ties:
    ``tiebreak``, then the lower index. O(V · m).

    >>> cumulative(np.array([[0.6, 0.2, 0.2], [0.0, 0.0, 0.0]]), np.zeros(3), VotingParams(budget=10)).scores.tolist()
    [6.0, 2.0, 2.0]
    """
    r = _check(ratings, tiebreak)
    sums = r.sum(axis=1, keepdims=True)
    share = np.divide(r, sums, out=np.zeros_like(r), where=sums > 0)
    points = params.budget * share.sum(axis=0)
    levels, ranking = _order([np.round(points, 9)], tiebreak)
    return MethodResult("cumulative", points, levels, ranking, {"budget": params.budget})


def pairwise_wins(ratings: FloatArray) -> IntArray:
    """``P[a, b]`` = number of voters rating a strictly above b. O(m² · V), vectorised."""
    r = np.asarray(ratings, dtype=np.float64)
    wins: IntArray = (r[:, :, None] > r[:, None, :]).sum(axis=0)
    return wins


@register("condorcet")
def condorcet(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Condorcet with Copeland completion: a beats b when more voters rate a above b than b
    above a. The Condorcet winner beats every other candidate; ranking is by Copeland score
    (1 per pairwise win, ½ per pairwise tie, 0 per loss), which puts a Condorcet winner first
    whenever one exists. Ties: ``tiebreak``, then the lower index. O(m² · V).

    >>> condorcet(np.array([[0.9, 0.5, 0.1], [0.1, 0.9, 0.5], [0.5, 0.1, 0.9]]), np.zeros(3), VotingParams()).scores.tolist()
    [1.0, 1.0, 1.0]
    """
    r = _check(ratings, tiebreak)
    P = pairwise_wins(r)
    m = r.shape[1]
    wins = (P > P.T).sum(axis=1)
    ties = (P == P.T).sum(axis=1) - 1  # minus the diagonal
    copeland = wins + 0.5 * ties
    cw = np.nonzero(wins == m - 1)[0]
    levels, ranking = _order([copeland], tiebreak)
    return MethodResult("condorcet", copeland, levels, ranking,
                        {"condorcet_winner": int(cw[0]) if len(cw) else None})


@register("range")
def range_voting(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams) -> MethodResult:
    """Range (score) voting: the mean rating over the voters; the highest wins. Ties:
    ``tiebreak``, then the lower index. O(V · m). In an assignment round it is the total
    suitability up to a constant, so the optimal assignment wins Range when it is offered.

    >>> range_voting(np.array([[1.0, 0.5], [0.0, 0.7]]), np.zeros(2), VotingParams()).scores.tolist()
    [0.5, 0.6]
    """
    r = _check(ratings, tiebreak)
    mean = r.mean(axis=0) if len(r) else np.zeros(r.shape[1])
    levels, ranking = _order([np.round(mean, 12)], tiebreak)
    return MethodResult("range", mean, levels, ranking)


@dataclass(frozen=True)
class HybridResult:
    scores: FloatArray  # (m,) Borda points over the methods
    normalized: FloatArray  # scores / (methods · (m − 1))
    ranking: tuple[int, ...]
    agreement: float  # share of the methods ranking the winner first or tied first
    kendall_w: float
    margin: float
    agreeing: tuple[str, ...] = ()  # the methods that rank the winner first or tied first

    @property
    def winner(self) -> int:
        return self.ranking[0]

    @property
    def levels(self) -> IntArray:
        """0 = best; candidates with equal hybrid points share a level."""
        return np.unique(-np.round(self.scores, 9), return_inverse=True)[1].reshape(-1)

    @property
    def tiers(self) -> tuple[tuple[int, ...], ...]:
        return tiers_of(self.levels, self.ranking)

    def to_json(self, digits: int = 4, **extra: Any) -> dict[str, Any]:
        """``ranking``, ``scores``, ``tiers``, ``ranking_text``, ``winner``, ``agreement`` (and the
        ``agreeing`` methods), ``kendall_w``, ``margin``, then ``extra``."""
        return {"ranking": list(self.ranking), "scores": [round(float(s), digits) for s in self.scores],
                "tiers": [list(t) for t in self.tiers], "ranking_text": ranking_text(self.tiers),
                "winner": self.winner, "agreement": round(self.agreement, digits), "agreeing": list(self.agreeing),
                "kendall_w": round(self.kendall_w, digits), "margin": round(self.margin, digits), **extra}


def kendall_w(levels: list[IntArray]) -> float:
    """Kendall's W of weak orders (``levels``: 0 = best), with the correction for ties."""
    M = len(levels)
    m = len(levels[0]) if M else 0
    if M == 0 or m < 2:
        return 1.0
    ranks = average_ranks(np.array(levels, dtype=float))  # (M, m)
    R = ranks.sum(axis=0)
    S = float(((R - R.mean()) ** 2).sum())
    T = 0.0
    for lv in levels:
        _, counts = np.unique(lv, return_counts=True)
        T += float((counts ** 3 - counts).sum())
    denom = M * M * (m ** 3 - m) - M * T
    return 1.0 if denom <= 0 else float(12.0 * S / denom)


def hybrid(results: Mapping[str, MethodResult], tiebreak: FloatArray) -> HybridResult:
    """Borda over the methods' weak orders (see the module docstring). O(methods · m²)."""
    levels = [res.levels for res in results.values()]
    m = len(tiebreak)
    points = np.zeros(m)
    for lv in levels:
        worse = (lv[None, :] > lv[:, None]).sum(axis=1)
        same = (lv[None, :] == lv[:, None]).sum(axis=1) - 1
        points += worse + 0.5 * same
    top = max(len(levels), 1) * max(m - 1, 1)
    normalized = points / top
    _, ranking = _order([points], tiebreak)
    winner = ranking[0]
    agreeing = tuple(name for name, res in results.items() if res.ranks_first(winner))
    agreement = len(agreeing) / max(len(results), 1)
    margin = float(normalized[ranking[0]] - normalized[ranking[1]]) if m > 1 else 1.0
    return HybridResult(points, normalized, ranking, float(agreement), kendall_w(levels), margin, agreeing)


def run_methods(ratings: FloatArray, tiebreak: FloatArray, params: VotingParams = VotingParams()) -> dict[str, MethodResult]:
    """Every registered method on the same ballots, in registration order."""
    return {name: fn(ratings, tiebreak, params) for name, fn in METHODS.items()}
