"""The exact reference on small sites: assignment + sequencing with travel as a CP-SAT model (OR-Tools).

The model of a :class:`~app.engine.schedule.problem.ScheduleProblem` (the continuous rules of
:mod:`app.engine.schedule.timing`, no collisions), minimising the makespan:

* an integer start and end (``end = start + duration``) per task in ``[0, H]``, ``H`` the
  makespan of the dispatcher's schedule carried out by the same rules (a feasible solution,
  given to the solver as a hint);
* per robot a circuit (``AddCircuit``) through a depot node and the tasks it can do: an arc
  ``depot → j`` means j is its first task (``start_j ≥ ready + distance(start, j)``), ``j → k``
  that k follows j (``start_k ≥ end_j + distance(j, k)``), a self-loop on j that the robot
  does not do j; every task is done by exactly one robot;
* dependencies ``start_j ≥ end_d``; tasks on one cell never overlap, and a cell takes one step
  to clear (intervals of ``duration + 1`` on a ``NoOverlap`` per shared cell: one step stricter
  than the timing rules when one robot does two tasks on one cell in a row);
* the plan's quality floor: Σ suitability of the chosen pairs ≥ ``floor`` (suitability in
  thousandths), so the reference faces the same constraint as the vote's candidates.

Laborie & Rogerie, "Reasoning with conditional time-intervals", FLAIRS 2008, for the
optional-interval view; OR-Tools' ``AddCircuit`` for the sequencing. The solver runs with a
time limit and a fixed seed on ``workers`` threads; the result says whether it proved the
optimum, and the best lower bound it found.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.engine.schedule.dispatch import dispatcher
from app.engine.schedule.problem import ScheduleProblem
from app.engine.schedule.timing import Sequences, evaluate


@dataclass
class CpsatResult:
    status: str  # "optimal", "feasible", "unknown" or "infeasible"
    makespan: int | None
    lower_bound: int
    seqs: Sequences | None
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return {"status": self.status, "makespan": self.makespan, "lower_bound": self.lower_bound,
                "seconds": round(self.seconds, 3)}


def solve_cpsat(problem: ScheduleProblem, *, floor: float = 0.0, time_limit_s: float = 30.0, workers: int = 2,
                seed: int = 0) -> CpsatResult:
    """The CP-SAT reference of ``problem`` (see the module docstring)."""
    from ortools.sat.python import cp_model

    p = problem
    n, m = p.n, p.m
    hint = dispatcher(p)
    H = int(evaluate(p, hint).makespan)
    if m == 0:
        return CpsatResult("optimal", 0, 0, tuple(() for _ in range(n)), 0.0)
    model = cp_model.CpModel()
    start = [model.new_int_var(0, H, f"s{j}") for j in range(m)]
    end = [model.new_int_var(0, H, f"e{j}") for j in range(m)]
    for j in range(m):
        model.add(end[j] == start[j] + int(p.duration[j]))
    does: dict[tuple[int, int], Any] = {}
    arcs_of: dict[int, dict[tuple[int, int], Any]] = {}
    for i in range(n):
        tasks = [j for j in range(m) if p.capable[i, j]]
        if not tasks:
            continue
        arcs: dict[tuple[int, int], Any] = {}
        depot = 0
        node = {j: k + 1 for k, j in enumerate(tasks)}
        arcs[(depot, depot)] = model.new_bool_var(f"idle{i}")
        for j in tasks:
            x = does[(i, j)] = model.new_bool_var(f"x{i}_{j}")
            arcs[(node[j], node[j])] = x.negated()
            first = arcs[(depot, node[j])] = model.new_bool_var(f"f{i}_{j}")
            model.add(start[j] >= int(p.ready[i]) + int(p.start_dist[i, j])).only_enforce_if(first)
            arcs[(node[j], depot)] = model.new_bool_var(f"l{i}_{j}")
            for k in tasks:
                if k != j:
                    lit = arcs[(node[j], node[k])] = model.new_bool_var(f"a{i}_{j}_{k}")
                    model.add(start[k] >= end[j] + int(p.task_dist[j, k])).only_enforce_if(lit)
        model.add_circuit([(a, b, lit) for (a, b), lit in arcs.items()])
        arcs_of[i] = arcs
    for j in range(m):
        model.add_exactly_one(does[(i, j)] for i in range(n) if (i, j) in does)
        for d in p.deps[j]:
            model.add(start[j] >= end[d])
    by_cell: dict[int, list[int]] = {}
    for j, c in enumerate(p.cells.tolist()):
        by_cell.setdefault(c, []).append(j)
    for tasks in by_cell.values():
        if len(tasks) > 1:
            model.add_no_overlap([model.new_interval_var(start[j], int(p.duration[j]) + 1, end[j] + 1, f"c{j}") for j in tasks])
    if floor > 0:
        model.add(sum(int(round(1000 * float(p.score[i, j]))) * x for (i, j), x in does.items())
                  >= int(1000 * floor - 1e-6))
    makespan = model.new_int_var(0, H, "makespan")
    model.add_max_equality(makespan, end)
    model.minimize(makespan)
    robot_of = {j: i for i, seq in enumerate(hint) for j in seq}
    for (i, j), x in does.items():
        model.add_hint(x, robot_of.get(j) == i)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit_s)
    solver.parameters.num_search_workers = int(workers)
    solver.parameters.random_seed = int(seed)
    code = solver.solve(model)
    status = {cp_model.OPTIMAL: "optimal", cp_model.FEASIBLE: "feasible", cp_model.INFEASIBLE: "infeasible"}.get(code, "unknown")
    seconds = solver.wall_time
    if status not in ("optimal", "feasible"):
        return CpsatResult(status, None, int(solver.best_objective_bound) if status == "unknown" else 0, None, seconds)
    seqs = []
    for i in range(n):
        mine = [j for j in range(m) if (i, j) in does and solver.value(does[(i, j)])]
        seqs.append(tuple(sorted(mine, key=lambda j: solver.value(start[j]))))
    return CpsatResult(status, int(solver.value(makespan)), int(solver.best_objective_bound), tuple(seqs), seconds)


__all__ = ["CpsatResult", "solve_cpsat"]
