"""One entry point for path planning: check the input, check reachability, search.

:func:`solve` validates the agents (:func:`~.instance.check_agents`), then checks
before any search that every agent can reach its goal at all: a goal in another
region of the free grid, a robot boxed in by obstacles, or a goal cell with no free
neighbour is reported as ``infeasible`` at once with the agent and the cell, never
as a silent timeout. Then it runs optimal CBS (:mod:`.cbs`) or bounded-suboptimal
ECBS (:mod:`.ecbs`) under the limits.

Round-by-round use (the plan pipeline): give every robot its start; an assigned
robot's goal is its task cell, every other robot's goal is its own start, so it may
step aside and come back. Starts must differ and goals must differ. ``holds[i] = h``
keeps robot ``i`` on its start for ``t = 0..h`` (still working at a task); it moves only
after, and the others make way.

*Prepared once, searched many times.* :func:`prepare` checks the input, builds the
environment (one exact-distance table per goal, from the grid's memo) and checks
reachability; :meth:`MapfProblem.solve` runs one search on it. Several searches on
one problem (a fallback from CBS to ECBS with growing weights) share the environment,
the WDG memo and the root paths (:class:`~.highlevel.RootPaths`): an ECBS attempt
starts from the root paths CBS already found, and an attempt stopped while building
its root leaves the paths it found to the next. :func:`solve` is ``prepare`` + one
``solve``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Integral
from typing import Any

from .cbs import CBS, CbsOptions, PairMemo
from .ecbs import ECBS
from .environment import UNREACHABLE_H, GridEnvironment
from .grid import Grid
from .highlevel import RootPaths, SearchOutcome
from .instance import MapfInputError, check_agents
from .lowlevel import Budget
from .result import MapfResult

ALGOS = ("cbs", "ecbs")
ECBS_OPTIONS = ("target_reasoning", "conflict_avoidance", "bypass")


def _check_limits(algo: str, w: float, time_limit_s: float | None, node_limit: int | None,
                  cancel: object, progress: object) -> None:
    if algo not in ALGOS:
        raise MapfInputError(f"algo: must be one of {', '.join(ALGOS)}, not {algo!r}")
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 1:
        raise MapfInputError(f"w: the suboptimality weight must be a number ≥ 1, not {w!r}")
    if time_limit_s is not None and (
        isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float))
        or not math.isfinite(time_limit_s) or time_limit_s <= 0
    ):
        raise MapfInputError(f"time_limit_s: must be a positive number of seconds, not {time_limit_s!r}")
    if node_limit is not None and (isinstance(node_limit, bool) or not isinstance(node_limit, int) or node_limit < 1):
        raise MapfInputError(f"node_limit: must be a whole number ≥ 1, not {node_limit!r}")
    for name, fn in (("cancel", cancel), ("progress", progress)):
        if fn is not None and not callable(fn):
            raise MapfInputError(f"{name}: must be a function, not {type(fn).__name__}")


def _ecbs_options(options: Mapping[str, Any] | None) -> dict[str, bool]:
    out = {"target_reasoning": True, "conflict_avoidance": True, "bypass": True}
    if options is None:
        return out
    if not isinstance(options, Mapping):
        raise MapfInputError("options: expected a mapping of option name to value")
    for key, value in options.items():
        if key not in ECBS_OPTIONS:
            known = ", ".join(ECBS_OPTIONS)
            hint = " (it applies to cbs only)" if key in CbsOptions.__dataclass_fields__ else ""
            raise MapfInputError(f"options.{key}: not an ecbs option{hint}; ecbs takes {known}")
        if not isinstance(value, bool):
            raise MapfInputError(f"options.{key}: must be true or false, not {value!r}")
        out[key] = value
    return out


def reachability_problem(env: GridEnvironment, names: Sequence[str]) -> tuple[int, tuple[int, int], str] | None:
    """The first agent that cannot reach its goal even alone: ``(agent, cell, why)``, or None."""
    grid = env.grid
    nbrs = grid.neighbors
    region_size: dict[int, int] = {}
    for a in range(env.num_agents):
        s, g = env.starts[a], env.goals[a]
        if s == g or env.distance(a, s) < UNREACHABLE_H:
            continue
        who = f"agent {a} ({names[a]})"
        sxy, gxy = grid.xy(s), grid.xy(g)
        if not nbrs[s]:
            return a, sxy, f"{who} is boxed in at {list(sxy)}: every neighbouring cell is an obstacle or outside the grid"
        if not nbrs[g]:
            return a, gxy, f"{who}: its goal {list(gxy)} cannot be entered, every neighbouring cell is an obstacle or outside the grid"
        if s not in region_size:
            region_size[s] = int((env.grid.distances_from(s) >= 0).sum())
        return a, gxy, (
            f"{who}: its goal {list(gxy)} cannot be reached from its start {list(sxy)}; they lie in separate regions "
            f"of the free grid (the start's region has {region_size[s]} cells)"
        )
    return None


def _check_holds(holds: Sequence[int] | None, names: Sequence[str]) -> list[int]:
    n = len(names)
    if holds is None:
        return [0] * n
    if isinstance(holds, (str, bytes, Mapping)) or not isinstance(holds, Sequence):
        raise MapfInputError(f"holds: expected one whole number of time steps per agent, not {type(holds).__name__}")
    if len(holds) != n:
        raise MapfInputError(f"holds: {len(holds)} holds for {n} agents (one each)")
    out: list[int] = []
    for k, h in enumerate(holds):
        if isinstance(h, bool) or not isinstance(h, Integral) or h < 0:
            raise MapfInputError(f"holds[{k}] ({names[k]}): must be a whole number of time steps ≥ 0, not {h!r}")
        out.append(int(h))
    return out


@dataclass
class MapfProblem:
    """A checked instance with what every search on it shares (see the module doc)."""

    grid: Grid
    names: list[str]
    starts: list[tuple[int, int]]
    goals: list[tuple[int, int]]
    holds: list[int]
    env: GridEnvironment | None
    problem: tuple[int, tuple[int, int], str] | None  # unreachable: (agent, cell, why)
    setup_s: float
    root: RootPaths = field(default_factory=lambda: RootPaths.empty(0))
    memo: PairMemo = field(default_factory=dict)

    def solve(
        self,
        *,
        algo: str = "cbs",
        w: float = 1.2,
        time_limit_s: float | None = None,
        node_limit: int | None = None,
        options: CbsOptions | Mapping[str, Any] | None = None,
        cancel: Callable[[], bool] | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None,
        incremental_cat: bool = True,
        started: float | None = None,
    ) -> MapfResult:
        """One search (arguments as :func:`solve`); ``runtime_s`` and the time limit count from
        ``started`` (a ``time.perf_counter()`` reading; default: now), ``stats.setup_s`` is the
        preparation. ``incremental_cat=False`` rebuilds the conflict-avoidance table at every
        node (the benchmark's baseline)."""
        started = time.perf_counter() if started is None else started
        _check_limits(algo, w, time_limit_s, node_limit, cancel, progress)
        if algo == "ecbs" and isinstance(options, CbsOptions):
            raise MapfInputError("options: CbsOptions apply to cbs; give ecbs a mapping")
        try:
            cbs_options = CbsOptions.parse(options) if algo == "cbs" else None
        except ValueError as exc:
            raise MapfInputError(str(exc)) from None
        ecbs_options = _ecbs_options(options) if algo == "ecbs" and not isinstance(options, CbsOptions) else None
        wf = float(w) if algo == "ecbs" else None
        names = self.names

        def result(**kw: Any) -> MapfResult:
            return MapfResult(algo=algo, names=names, w=wf, runtime_s=time.perf_counter() - started, **kw)

        setup = {"setup_s": round(self.setup_s, 6)}
        if self.env is None:
            return result(status="optimal" if algo == "cbs" else "bounded", paths=[], sum_of_costs=0, makespan=0,
                          lower_bound=0, bound=1.0)
        env = self.env
        if self.problem is not None:
            agent, cell, why = self.problem
            return result(status="infeasible", message=why, agent=agent, cell=cell, lower_bound=None, stats=setup)
        budget = Budget(deadline=None if time_limit_s is None else started + float(time_limit_s), cancel=cancel)
        search: CBS | ECBS
        if algo == "cbs":
            search = CBS(env, cbs_options, budget=budget, progress=progress, node_limit=node_limit, memo=self.memo,
                         root=self.root, incremental_cat=incremental_cat)
        else:
            assert wf is not None and ecbs_options is not None
            search = ECBS(env, wf, budget=budget, progress=progress, node_limit=node_limit, root=self.root,
                          incremental_cat=incremental_cat, **ecbs_options)
        outcome: SearchOutcome = search.search()
        stats = {**setup, **outcome.stats}
        if outcome.status == "solved":
            assert outcome.paths is not None and outcome.cost is not None
            paths = [env.xy_path(p) for p in outcome.paths]
            costs = [len(p) - 1 for p in paths]
            lower = outcome.lower_bound if algo == "ecbs" else outcome.cost
            bound = (outcome.cost / lower) if lower else 1.0
            return result(status="optimal" if algo == "cbs" else "bounded", paths=paths, sum_of_costs=sum(costs),
                          makespan=max(costs), lower_bound=lower, bound=bound, stats=stats)
        if outcome.status == "timeout":
            limit = {"time_limit": f"the time limit of {time_limit_s} s", "node_limit": f"the node limit of {node_limit}",
                     "cancel": "cancellation"}.get(outcome.stopped_by or "", "a limit")
            return result(status="timeout", lower_bound=outcome.lower_bound, stopped_by=outcome.stopped_by, stats=stats,
                          message=f"stopped by {limit} before a solution was found; best lower bound {outcome.lower_bound}")
        return result(status="infeasible", stats=stats, lower_bound=outcome.lower_bound,
                      message="no collision-free solution exists: the search exhausted every way of resolving the conflicts")


def prepare(
    grid: Grid,
    starts: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]],
    *,
    names: Sequence[str] | None = None,
    holds: Sequence[int] | None = None,
) -> MapfProblem:
    """Check the agents (and ``holds``), build the environment and check reachability, once.

    Bad input raises :class:`~.instance.MapfInputError` naming the field (``goals[1]``,
    ``holds[2]``); an agent that cannot reach its goal even alone is kept as the
    problem's ``infeasible`` answer, given by every :meth:`MapfProblem.solve`.
    """
    started = time.perf_counter()
    if names is not None:
        names = [str(n) for n in names]
        if len(set(names)) != len(names):
            raise MapfInputError("names: agent names must be distinct")
    start_cells, goal_cells = check_agents(grid, starts, goals, names)
    names = list(names) if names is not None else [f"agent{k}" for k in range(len(start_cells))]
    hold_steps = _check_holds(holds, names)
    if not start_cells:
        return MapfProblem(grid, names, [], [], [], None, None, time.perf_counter() - started)
    env = GridEnvironment(grid, start_cells, goal_cells, hold_steps)
    problem = reachability_problem(env, names)
    return MapfProblem(grid, names, start_cells, goal_cells, hold_steps, env, problem, time.perf_counter() - started,
                       RootPaths.empty(len(start_cells)))


def solve(
    grid: Grid,
    starts: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]],
    *,
    algo: str = "cbs",
    w: float = 1.2,
    time_limit_s: float | None = None,
    node_limit: int | None = None,
    options: CbsOptions | Mapping[str, Any] | None = None,
    cancel: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    names: Sequence[str] | None = None,
    holds: Sequence[int] | None = None,
) -> MapfResult:
    """Collision-free paths for agents on ``grid`` from ``starts`` to ``goals`` (cells ``(x, y)``).

    ``algo="cbs"``: optimal (status ``optimal``); ``algo="ecbs"``: sum of costs ≤ ``w`` ×
    optimal (status ``bounded``). ``options`` switches the improvements
    (:class:`~.cbs.CbsOptions` for CBS; ``target_reasoning``, ``conflict_avoidance``,
    ``bypass`` for ECBS). ``time_limit_s`` and ``node_limit`` (high-level expansions)
    stop the search with status ``timeout`` and the best lower bound; ``cancel()`` is
    polled cooperatively (``stopped_by="cancel"``); ``progress(dict)`` receives
    ``nodes_expanded``, ``nodes_generated``, ``open``, ``lower_bound``, ``elapsed_s``
    about twice a second. ``holds[i]``: agent ``i`` stays on its start for ``t = 0..holds[i]``
    (its cost is still its final arrival). Bad input raises
    :class:`~.instance.MapfInputError` (a ``ValueError``) naming the field.
    """
    started = time.perf_counter()
    _check_limits(algo, w, time_limit_s, node_limit, cancel, progress)
    problem = prepare(grid, starts, goals, names=names, holds=holds)
    return problem.solve(algo=algo, w=w, time_limit_s=time_limit_s, node_limit=node_limit, options=options,
                         cancel=cancel, progress=progress, started=started)
