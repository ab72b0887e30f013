"""Non-voting assignment baselines over a suitability matrix: greedy and an auction.

Both take ``scores``, a numpy ``n_robots × n_tasks`` matrix of finite values ≥ 0 where
``0`` means infeasible, and return a matching as a list of ``(robot, task)`` index pairs,
sorted by robot: every robot at most one task, every task at most one robot, never a pair
scored 0. They are the comparison points of the evaluation (``hvbta bench eval``) beside the optimal
matcher (Jonker-Volgenant, ``scipy.optimize.linear_sum_assignment``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .arrays import FloatArray

Pairs = list[tuple[int, int]]
DEFAULT_EPS = 1e-3


def _scores(scores: Any) -> FloatArray:
    """``scores`` as a float 2-D array; raises ValueError naming the problem."""
    try:
        matrix = np.asarray(scores, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("scores: must be a matrix of numbers") from None
    if matrix.ndim != 2:
        raise ValueError(f"scores: must be a 2-D matrix (robots × tasks), got {matrix.ndim} dimension(s)")
    if not np.isfinite(matrix).all():
        raise ValueError("scores: must be finite (no NaN or infinity)")
    if (matrix < 0).any():
        i, j = map(int, np.argwhere(matrix < 0)[0])
        raise ValueError(f"scores: must be ≥ 0 (0 means infeasible), got {matrix[i, j]:g} at robot {i}, task {j}")
    return matrix


def greedy(scores: Any) -> Pairs:
    """Repeatedly take the highest-scoring feasible pair whose robot and task are both free.

    Ties: the lower robot index, then the lower task index. The result is a maximal
    matching of the feasible pairs with at least half the optimal total (the classic
    bound of greedy weighted matching). O(k log k) for k feasible pairs.

    >>> greedy([[0.9, 0.8], [0.85, 0.0]])
    [(0, 0)]
    """
    matrix = _scores(scores)
    rows, cols = np.nonzero(matrix > 0)
    order = np.lexsort((cols, rows, -matrix[rows, cols]))  # last key first: score desc, robot, task
    robot_free = np.ones(matrix.shape[0], dtype=bool)
    task_free = np.ones(matrix.shape[1], dtype=bool)
    pairs: Pairs = []
    limit = min(matrix.shape)
    for k in order:
        i, j = int(rows[k]), int(cols[k])
        if robot_free[i] and task_free[j]:
            robot_free[i] = task_free[j] = False
            pairs.append((i, j))
            if len(pairs) == limit:
                break
    return sorted(pairs)


def auction(scores: Any, eps: float = DEFAULT_EPS) -> Pairs:
    """Bertsekas' auction algorithm (forward, Jacobi bidding) for the assignment problem.

    D. P. Bertsekas, "The auction algorithm: a distributed relaxation method for the
    assignment problem", Annals of Operations Research 14 (1988) 105–123; the asymmetric
    and inequality-constrained forms follow Bertsekas, Castañon and Tsaknakis, "Reverse
    auction and the solution of inequality constrained assignment problems", SIAM J.
    Optim. 3 (1993) 268–299.

    The smaller side bids (robots, or tasks when there are fewer tasks). Each bidder
    also owns a private null object worth 0 (staying unassigned), so no one has to take
    an infeasible pair. Prices start at 0. In every round each unassigned bidder finds
    its best object j (value ``a_ij − p_j``; ties: the lower index) and the second-best
    value w (at least the null object's 0); with best value ≤ 0 it takes its null object
    for good, otherwise it bids ``p_j + (a_ij − p_j) − w + eps``. Each object goes to its
    highest bid (ties: the lower bidder index), its price rises to that bid and its
    former holder bids again. Prices never exceed ``max(a) + eps``, so it terminates
    after at most ``objects · (max(a) + eps) / eps`` accepted bids. With zero initial
    prices the forward auction is valid for the asymmetric problem and ends in
    eps-complementary slackness: the total is within ``min(n_robots, n_tasks) · eps`` of
    the optimum (exactly optimal for integer scores when ``eps < 1 / min(n_r, n_t)``).

    >>> auction([[0.9, 0.8], [0.85, 0.0]])
    [(0, 1), (1, 0)]
    """
    matrix = _scores(scores)
    if isinstance(eps, bool) or not isinstance(eps, (int, float, np.floating)) or not np.isfinite(eps) or eps <= 0:
        raise ValueError(f"eps: must be a finite number > 0, got {eps!r}")
    transposed = matrix.shape[1] < matrix.shape[0]
    benefit = matrix.T if transposed else matrix  # rows bid: the smaller side
    m, n = benefit.shape
    if m == 0 or n == 0:
        return []
    value = np.where(benefit > 0, benefit, -np.inf)
    price = np.zeros(n)
    holder = np.full(n, -1)
    bidders = np.arange(m)
    while bidders.size:
        net = value[bidders] - price  # (bidders, objects)
        best = np.argmax(net, axis=1)
        top = net[np.arange(bidders.size), best]
        net[np.arange(bidders.size), best] = -np.inf
        second = np.maximum(net.max(axis=1), 0.0)
        active = top > 0  # the others settle on their null object
        bidders, best, bid = bidders[active], best[active], (price[best] + top - second + eps)[active]
        if not bidders.size:
            break
        order = np.lexsort((bidders, -bid, best))  # per object: highest bid, then lowest bidder
        first = np.ones(order.size, dtype=bool)
        first[1:] = best[order[1:]] != best[order[:-1]]
        winners = order[first]
        objects = best[winners]
        outbid = holder[objects]
        holder[objects] = bidders[winners]
        price[objects] = bid[winners]
        lost = np.ones(bidders.size, dtype=bool)
        lost[winners] = False
        bidders = np.sort(np.concatenate([bidders[lost], outbid[outbid >= 0]]))
    pairs = [(int(holder[j]), j) for j in range(n) if holder[j] >= 0]
    if transposed:
        pairs = [(j, i) for i, j in pairs]
    return sorted(pairs)
