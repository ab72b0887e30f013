"""The six voting methods (hand-worked examples, ties included), the hybrid, and pref_voting as an oracle."""

from __future__ import annotations

import numpy as np
import pytest

from app.engine.voting import (
    METHODS,
    VotingParams,
    approval,
    average_ranks,
    borda,
    condorcet,
    cumulative,
    grades,
    hybrid,
    kendall_w,
    majority_judgment,
    majority_value,
    range_voting,
    run_methods,
)

P = VotingParams()
Z3 = np.zeros(3)


def test_six_methods_are_registered_with_one_signature():
    assert list(METHODS) == ["borda", "approval", "majority_judgment", "cumulative", "condorcet", "range"]
    r = np.array([[0.9, 0.4, 0.1], [0.2, 0.8, 0.5]])
    for name, fn in METHODS.items():
        res = fn(r, Z3, P)
        assert res.method == name and sorted(res.ranking) == [0, 1, 2] and res.winner == res.ranking[0]
        assert res.levels.shape == (3,) and res.scores.shape == (3,)


def test_borda_counts_half_points_for_ties_and_breaks_ties_by_total_then_index():
    r = np.array([[0.9, 0.5, 0.5], [0.2, 0.8, 0.2]])
    res = borda(r, Z3, P)
    assert res.scores.tolist() == [2.5, 2.5, 1.0]
    assert res.ranking == (0, 1, 2) and res.levels.tolist() == [0, 0, 1]
    assert borda(r, np.array([0.0, 1.0, 0.0]), P).ranking == (1, 0, 2)


def test_approval_threshold_is_inclusive_and_candidate_zero_can_win():
    r = np.array([[0.7, 0.69, 0.2], [0.71, 0.9, 0.0], [0.1, 0.1, 0.1]])
    res = approval(r, Z3, VotingParams(approval_threshold=0.7))
    assert res.scores.tolist() == [2, 1, 0] and res.winner == 0
    assert approval(r, Z3, VotingParams(approval_threshold=0.69)).scores.tolist() == [2, 2, 0]


def test_majority_judgment_grades_lower_median_and_majority_values():
    assert grades(np.array([0.0, 0.19, 0.2, 0.59, 0.6, 0.85, 0.9, 1.0])).tolist() == [0, 0, 1, 2, 3, 4, 5, 5]
    assert majority_value(np.array([5, 0, 4])).tolist() == [4, 0, 5]
    assert majority_value(np.array([0, 5])).tolist() == [0, 5]  # lower median with an even count
    # equal medians (very good); removing it leaves {reject, excellent} vs {poor, excellent}: 1 wins
    r = np.array([[0.95, 0.95], [0.1, 0.85], [0.85, 0.3]])
    res = majority_judgment(r, np.zeros(2), P)
    assert res.ranking == (1, 0) and res.scores.tolist() == [4, 4] and res.details["median_grades"] == ["very good"] * 2
    # not by index, not by mean: candidate 0 has the higher mean but the lower median
    r = np.array([[1.0, 0.65], [1.0, 0.65], [0.0, 0.65], [0.0, 0.65], [0.0, 0.65]])
    assert majority_judgment(r, np.array([1.0, 0.0]), P).winner == 1
    # identical grade multisets tie; the tie-break decides
    r = np.array([[0.95, 0.5], [0.5, 0.95]])
    res = majority_judgment(r, np.array([0.0, 1.0]), P)
    assert res.levels.tolist() == [0, 0] and res.ranking == (1, 0)


def test_cumulative_spreads_a_budget_and_lets_zero_voters_abstain():
    r = np.array([[0.6, 0.2, 0.2], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    res = cumulative(r, Z3, VotingParams(budget=10))
    assert res.scores.tolist() == pytest.approx([6.0, 12.0, 2.0]) and res.winner == 1


def test_condorcet_winner_cycles_and_pairwise_ties():
    r = np.array([[0.9, 0.5, 0.1], [0.8, 0.9, 0.1], [0.1, 0.5, 0.9]])
    res = condorcet(r, Z3, P)
    # 1 beats 0 (two voters to one) and 2 (two to one); 0 beats 2
    assert res.details["condorcet_winner"] == 1 and res.scores.tolist() == [1.0, 2.0, 0.0] and res.winner == 1
    cycle = np.array([[0.9, 0.5, 0.1], [0.1, 0.9, 0.5], [0.5, 0.1, 0.9]])
    res = condorcet(cycle, np.array([0.0, 0.0, 1.0]), P)
    assert res.details["condorcet_winner"] is None and res.scores.tolist() == [1.0, 1.0, 1.0] and res.winner == 2
    tie = np.array([[0.9, 0.1], [0.1, 0.9], [0.5, 0.5]])  # one voter each way, one indifferent
    assert condorcet(tie, np.zeros(2), P).scores.tolist() == [0.5, 0.5]


def test_range_is_the_mean_rating():
    r = np.array([[1.0, 0.5], [0.0, 0.7]])
    assert range_voting(r, np.zeros(2), P).scores.tolist() == pytest.approx([0.5, 0.6])


def test_hybrid_is_borda_over_the_methods_with_agreement():
    unanimous = np.array([[0.9, 0.75, 0.1], [0.8, 0.3, 0.2]])  # every method: 0 > 1 > 2, strictly
    res = run_methods(unanimous, Z3)
    h = hybrid(res, Z3)
    assert h.winner == 0 and h.agreement == 1.0 and h.kendall_w == pytest.approx(1.0)
    assert h.scores.tolist() == [12.0, 6.0, 0.0] and h.margin == pytest.approx(0.5)
    split = np.array([[1.0, 0.75, 0.0], [1.0, 0.75, 0.0], [0.0, 0.75, 1.0]])
    res = run_methods(split, Z3)
    h = hybrid(res, Z3)
    winners = {name: r.winner for name, r in res.items()}
    assert h.agreement == sum(w == h.winner for w in winners.values()) / 6
    assert 0 <= h.kendall_w < 1
    assert kendall_w([np.array([0, 1, 2]), np.array([2, 1, 0])]) == pytest.approx(0.0)


@pytest.mark.parametrize("bad", [np.array([[0.5, np.nan]]), np.array([[1.5, 0.0]]), np.array([[-0.1, 0.0]]),
                                 np.zeros((2, 0)), np.zeros(3)])
def test_ballots_are_validated(bad):
    with pytest.raises(ValueError, match="ratings"):
        borda(bad, np.zeros(bad.shape[-1] if bad.ndim == 2 else 3), P)


def test_tiebreak_length_and_params_are_validated():
    with pytest.raises(ValueError, match="tiebreak"):
        range_voting(np.zeros((2, 3)), np.zeros(2), P)
    for kwargs, needle in [({"approval_threshold": 1.5}, "approval_threshold"), ({"budget": 0}, "budget"),
                           ({"grade_bands": (0.5, 0.4)}, "grade_bands"), ({"grade_bands": ()}, "grade_bands")]:
        with pytest.raises(ValueError, match=needle):
            VotingParams(**kwargs)


# --------------------------------------------------------------------------- pref_voting as an oracle


@pytest.fixture(scope="module")
def pv():
    """pref_voting (test oracle only; its first import compiles for seconds)."""
    import pref_voting.c1_methods as c1
    import pref_voting.grade_methods as gm
    from pref_voting.grade_profiles import GradeProfile
    from pref_voting.profiles import Profile
    from pref_voting.profiles_with_ties import ProfileWithTies

    return {"Profile": Profile, "ProfileWithTies": ProfileWithTies, "GradeProfile": GradeProfile, "gm": gm, "c1": c1}


def _weak_orders(r: np.ndarray) -> list[dict[int, int]]:
    """Each voter's weak order as pref_voting rankings (1 = best; equal ratings share a rank)."""
    out = []
    for row in r:
        levels = {v: k + 1 for k, v in enumerate(sorted(set(row.tolist()), reverse=True))}
        out.append({c: levels[v] for c, v in enumerate(row.tolist())})
    return out


def test_against_pref_voting_on_random_ballots(pv):
    rng = np.random.default_rng(7)
    for _ in range(12):
        V, m = int(rng.integers(3, 12)), int(rng.integers(2, 6))
        r = np.round(rng.random((V, m)), 1)  # one decimal: plenty of ties
        tb = np.zeros(m)
        ours = run_methods(r, tb)
        # Borda on weak orders: ours = (m − 1) V / 2 + symmetric Borda / 2
        pwt = pv["ProfileWithTies"](_weak_orders(r), candidates=list(range(m)))
        sym = pwt.borda_scores()
        assert ours["borda"].scores.tolist() == pytest.approx([(m - 1) * V / 2 + sym[c] / 2 for c in range(m)])
        # Copeland: pref_voting scores win/tie/loss as 1/0/−1, ours 1/½/0
        cop = pwt.copeland_scores()
        assert ours["condorcet"].scores.tolist() == pytest.approx([(cop[c] + m - 1) / 2 for c in range(m)])
        assert ours["condorcet"].details["condorcet_winner"] == pwt.condorcet_winner()
        # Approval: the same winners before our tie-break
        approved = [{c: int(v >= P.approval_threshold) for c, v in enumerate(row)} for row in r]
        winners = pv["gm"].approval(pv["GradeProfile"](approved, [0, 1], candidates=list(range(m))))
        top = ours["approval"].scores.max()
        assert sorted(np.nonzero(ours["approval"].scores == top)[0].tolist()) == winners
        # Majority Judgment: same lower medians; our winner is one of theirs (majority value refines the gauge)
        g = grades(r)
        gp = pv["GradeProfile"]([{c: int(x) for c, x in enumerate(row)} for row in g], list(range(6)),
                                candidates=list(range(m)))
        assert ours["majority_judgment"].scores.tolist() == [gp.median(c) for c in range(m)]
        assert ours["majority_judgment"].winner in pv["gm"].majority_judgement(gp)
        # Range: the mean
        assert ours["range"].scores.tolist() == pytest.approx([float(r[:, c].mean()) for c in range(m)])


def test_average_ranks_equal_scipys_rankdata_with_ties():
    from scipy.stats import rankdata

    rng = np.random.default_rng(5)
    for shape in [(1, 1), (1, 7), (4, 3), (30, 12), (200, 2)]:
        for levels in (2, 5, 1000):  # many ties, some, almost none
            x = rng.integers(0, levels, size=shape) / levels
            assert np.array_equal(average_ranks(x), rankdata(x, axis=1, method="average")), (shape, levels)
    assert average_ranks(np.array([3.0, 1.0, 3.0, 2.0])).tolist() == [3.5, 1.0, 3.5, 2.0]
    assert average_ranks(np.zeros((0, 4))).shape == (0, 4)


def test_ties_are_tiers_and_a_method_tied_first_agrees():
    # Three voters who cannot tell candidates 0 and 1 apart, and rate 2 lower: every method
    # ties 0 and 1 first; the tie-break (candidate 1's larger total) picks 1 for every one.
    tied = np.array([[0.8, 0.8, 0.2], [0.9, 0.9, 0.1], [0.7, 0.7, 0.6]])
    totals = np.array([1.0, 2.0, 0.0])
    res = run_methods(tied, totals)
    for name, r in res.items():
        assert r.tiers[0] == (1, 0), name
        assert r.to_json()["ranking_text"].startswith("#1 = #0"), name
        assert r.to_json()["tied_first"] == [1, 0]
    h = hybrid(res, totals)
    assert h.winner == 1 and h.agreement == 1.0 and set(h.agreeing) == set(res)
    assert h.tiers == ((1, 0), (2,))
    # A method whose own first choice is another candidate, tied with the winner, still agrees;
    # one that ranks the winner strictly second does not.
    from app.engine.voting import MethodResult, tiers_of
    a = MethodResult("a", np.zeros(3), np.array([0, 0, 1]), (0, 1, 2))
    b = MethodResult("b", np.zeros(3), np.array([0, 1, 2]), (0, 1, 2))
    assert a.ranks_first(1) and not b.ranks_first(1)
    assert tiers_of(np.array([1, 0, 0]), (1, 2, 0)) == ((1, 2), (0,))
