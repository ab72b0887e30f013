"""Lifelong paths: every robot visits its ordered goals (cell, earliest start, dwell) without collisions.

Each robot carries a sequence of :class:`Visit` s (a task's cell, its duration, the tasks it
waits for). A task **starts** when its robot stands on the cell and every task it depends on
has ended, and **ends** ``duration`` steps later; the robot then heads for its next visit. So
the times are those of the collision-free paths, not estimates.

**Scheme.** Goals change only when a task ends, so the plan is an event loop over task ends
(the *system* of Rolling-Horizon Collision Resolution, Li, Tinka, Kiesel, Durham, Kumar &
Koenig, "Lifelong multi-agent path finding in large-scale warehouses", AAAI 2021, replanning
at every goal change). At each event the robots whose goal changed get new paths:

* ``prioritized`` (token passing, Ma, Li, Kumar & Koenig, "Lifelong multi-agent path finding
  for online pickup and delivery tasks", AAMAS 2017): one robot at a time plans with SIPP
  (:mod:`.sipp`) around every other robot's committed path in the reservation table
  (:mod:`.reservations`); a robot rests on its goal until its next one. Scales to fleets of
  hundreds: each goal is searched once.
* ``joint``: every robot is re-planned together by CBS (optimal for the current goals: the
  sum of costs of the remaining moves) or ECBS, robots at work held on their cell; the
  planner's ladder CBS → ECBS(w) → ECBS(1.5w) → ECBS(3w) as in the rounds, and an event
  whose joint search runs out of its share of the time falls back to ``prioritized`` for
  that event (recorded).

``auto`` takes ``joint`` up to ``joint_max_agents`` robots, else ``prioritized``.

**One robot per goal cell** (lifelong MAPF needs *well-formed* goals: Ma et al. 2017). A cell
is the goal of one robot at a time. A robot whose next cell is taken by a robot that needs it
(at work there, or heading there for an earlier task) waits where it is (*deferred*) and gets
the cell when it is free, in the order of the tasks' estimated starts; a robot whose
estimated start is earlier takes the cell from a robot that has not started there (which
then waits aside). A robot resting on a cell someone needs — done with its work, or waiting
for another cell — is sent to the nearest **parking** cell that is nobody's goal (and, where
possible, no pending task's cell); a robot done with its last task among work still to do (on
a task cell, or next to one) parks at once, to keep the work area clear. If a prioritized search finds no path because resting
robots wall it in, those robots are parked off the robot's shortest path and it tries again;
a path much longer than the shortest one (:data:`DETOUR_STEPS`, :data:`DETOUR_SHARE`) asks
the robots on the shortest one that are only waiting (for dependencies or a cell, or with
nothing left to do) to step aside the same way.

**Pace.** The time limit is hard, so the plan watches its pace: the time the tasks left would
take, projected from the time per search so far (:data:`SEARCHES_PER_TASK` searches per task)
or, when smaller, from the time per task done. When that exceeds 0.8 of the time left, robots
are no longer asked to step aside for detours (the most searches for the least gain: longer
paths, a plan on time); when it falls below 0.4 of it, they are again. The steps without
detours are recorded (``stats["degraded"]``, ``stats["degraded_steps"]``), so a plan made on
a busy machine says what it gave up.

**Failure** is never silent: a plan that cannot go on (a goal that stays unreachable, the
time limit, a cycle of robots waiting for each other's cells) stops with a
:class:`~app.engine.schedule.rounds.PathFailure`-shaped record naming the robot and the cell,
and the paths so far are not served as a plan.

Output: per robot one cell per time step from 0 to its last move (:class:`LifelongPlan`),
every task as carried out (arrival, release, start, end), one record per event.
"""

from __future__ import annotations

import heapq
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .grid import Distances, Grid
from .reservations import Reservations
from .sipp import SippStopped, sipp

Cell = tuple[int, int]
Mode = Literal["auto", "joint", "prioritized"]
MODES = ("auto", "joint", "prioritized")
UNBLOCK_TRIES = 3
DETOUR_STEPS = 4  # a path this many steps longer than the shortest one …
DETOUR_SHARE = 0.25  # … and by this share of its length asks waiting robots on the way to step aside
SEARCHES_PER_TASK = 1.5
"""Searches a task costs, for the pace (measured: 1.1–2.6 on generated and chain work packages
of 100–1,000 robots, with detours; about 1.2 without)."""
SLOW, FAST = 0.8, 0.4  # the pace's thresholds: projected ÷ time left that stops and resumes detours


@dataclass(frozen=True)
class Visit:
    """One goal of a robot: ``task`` at ``cell`` for ``duration`` steps once ``depends_on`` have ended.
    ``order`` (an estimated start) decides who gets a cell first when several robots want it."""

    task: str
    cell: Cell
    duration: int
    depends_on: tuple[str, ...] = ()
    order: float = 0.0


@dataclass(frozen=True)
class Executed:
    """A task as carried out on the paths."""

    task: str
    robot: int
    cell: Cell
    arrival: int
    release: int
    start: int
    end: int


@dataclass
class EventRecord:
    """What one event did: its time, the robots re-planned, how, and how long it took."""

    time: int
    replanned: int
    solver: str
    runtime_s: float
    expanded: int = 0
    fallback: str | None = None
    parked: list[dict[str, Any]] = field(default_factory=list)
    status: str | None = None  # joint: the search's status (optimal, bounded)
    bound: float | None = None  # joint: what its paths guarantee (1 = optimal for the event's goals)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"time": self.time, "replanned": self.replanned, "solver": self.solver,
                               "runtime_s": round(self.runtime_s, 4), "expanded": self.expanded}
        if self.status is not None:
            out["status"] = self.status
            out["bound"] = None if self.bound is None else round(self.bound, 6)
        if self.fallback:
            out["fallback"] = self.fallback
        if self.parked:
            out["parked"] = self.parked
        return out


@dataclass(frozen=True)
class LifelongFailure:
    """Why the lifelong plan stopped: ``kind`` is ``infeasible``, ``timeout``, ``stuck`` or ``cancelled``."""

    time: int
    kind: str
    message: str
    robot: str | None = None
    cell: Cell | None = None


@dataclass
class LifelongPlan:
    names: list[str]
    timelines: list[list[Cell]]
    executed: list[Executed]
    events: list[EventRecord]
    mode: str
    failure: LifelongFailure | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.failure is None

    @property
    def makespan(self) -> int:
        """When the last task ends (0 without tasks)."""
        return max((e.end for e in self.executed), default=0)

    @property
    def sum_of_costs(self) -> int:
        """Σ over robots of the time of their last move."""
        return sum(len(line) - 1 for line in self.timelines)


class _Stop(Exception):
    def __init__(self, failure: LifelongFailure):
        super().__init__(failure.message)
        self.failure = failure


class _Lifelong:
    """State of one lifelong plan (see the module docstring)."""

    def __init__(self, grid: Grid, names: Sequence[str], starts: Sequence[Sequence[int]], agents: Sequence[int],
                 visits: dict[int, list[Visit]], *, mode: str, deadline: float, cancel: Callable[[], bool] | None,
                 clock: Callable[[], float], joint: Callable[..., Any] | None, joint_share: float = 0.5):
        self.grid = grid
        self.names = list(names)
        self.agents = list(agents)
        self.visits = {r: list(visits.get(r, [])) for r in self.agents}
        self.mode = mode
        self.deadline = deadline
        self.started_at = clock()
        self.cancel = cancel
        self.clock = clock
        self.joint = joint
        self.joint_share = joint_share  # of an event's part of the remaining time (the rest: the fallback)
        self.neighbors = grid.neighbors
        self.cid = {r: grid.cell_id(starts[r]) for r in range(len(starts))}
        self.path: dict[int, list[int]] = {r: [self.cid[r]] for r in self.agents}
        self.goal: dict[int, int] = {r: self.cid[r] for r in self.agents}
        self.owner: dict[int, int] = {c: r for r, c in self.goal.items()}
        self.k: dict[int, int] = {r: 0 for r in self.agents}
        self.arrival: dict[int, int] = {r: 0 for r in self.agents}
        self.free: dict[int, int] = {r: 0 for r in self.agents}  # when its last task ended
        self.started: dict[int, int | None] = {r: None for r in self.agents}
        self.active = [r for r in self.agents if self.visits[r]]  # robots with visits left, in order
        self.cell_of = {v.task: grid.cell_id(v.cell) for r in self.agents for v in self.visits[r]}  # task → its cell
        self.stalled: set[int] = set()  # robots whose goal is walled in by robots at work: re-tried at every event
        self.staged: dict[int, int] = {}  # robot → the cell it waits next to
        self.clear_done = True
        self.detours = True  # asking waiting robots to step aside for a long detour (off when time runs short)
        self.degraded: str | None = None  # why detours were first stopped
        self.degraded_steps: list[list[int | None]] = []  # [from, to] steps without detours (to None: to the end)
        # a robot done with its work leaves a busy spot (measured: half the path time at 1,000 robots)
        self.counts = {"searches": 0, "no_path": 0, "detours": 0}
        self.waiting: dict[int, list[int]] = {}
        self.table = Reservations()
        for r in self.agents:
            self.table.add_path(r, [self.cid[r]], 0)
        self.task_end: dict[str, int] = {}
        tasks = [v for r in self.agents for v in self.visits[r]]
        self.total_tasks = len(tasks)
        names_in_plan = {v.task for v in tasks}
        self.deps_of = {v.task: [d for d in v.depends_on if d in names_in_plan] for v in tasks}
        self.missing = {v.task: len(self.deps_of[v.task]) for v in tasks}
        self.dependants: dict[str, list[str]] = {}
        for v in tasks:
            for d in v.depends_on:
                if d in names_in_plan:
                    self.dependants.setdefault(d, []).append(v.task)
        self.release: dict[str, int] = {v.task: 0 for v in tasks if self.missing[v.task] == 0}
        self.pending_cells: dict[int, int] = {}
        for v in tasks:
            c = grid.cell_id(v.cell)
            self.pending_cells[c] = self.pending_cells.get(c, 0) + 1
        self.executed: list[Executed] = []
        self.events: list[EventRecord] = []
        self.queue: list[tuple[int, int, int]] = []  # (priority, sequence, robot) to re-plan at this event
        self.seq = 0
        self.record: EventRecord | None = None

    # ------------------------------------------------------------------ helpers

    def visit(self, r: int) -> Visit | None:
        k = self.k[r]
        return self.visits[r][k] if k < len(self.visits[r]) else None

    def wants(self, r: int) -> int | None:
        v = self.visit(r)
        return self.cell_of[v.task] if v is not None else None

    def position(self, r: int, t: int) -> int:
        line = self.path[r]
        return line[t] if t < len(line) else line[-1]

    def heuristic(self, goal: int) -> Distances:
        """Exact distances to ``goal`` (the grid's memo: one search per cell for the whole plan)."""
        return self.grid.distances_to(goal)

    def check(self, t: int) -> None:
        if self.cancel is not None and self.cancel():
            raise _Stop(LifelongFailure(t, "cancelled", f"step {t}: cancelled"))
        if self.clock() >= self.deadline:
            raise _Stop(LifelongFailure(t, "timeout", f"step {t}: the path stage's time limit ran out with "
                                        f"{self.total_tasks - len(self.task_end)} of {self.total_tasks} tasks left"))

    # ------------------------------------------------------------------ goals

    def _set_goal(self, r: int, cell: int, priority: int) -> None:
        old = self.goal[r]
        if self.owner.get(old) == r:
            del self.owner[old]
        self.goal[r] = cell
        self.owner[cell] = r
        self.seq += 1
        heapq.heappush(self.queue, (priority, self.seq, r))
        if old != cell:
            self._hand_over(old)

    def _hand_over(self, cell: int) -> None:
        """Give a cell that became free to the waiting robot with the earliest estimated start."""
        if cell in self.owner:
            return
        waiting = [r for r in self.waiting.get(cell, []) if self.wants(r) == cell]
        self.waiting[cell] = waiting
        if waiting:
            r = min(waiting, key=lambda r: (self.visit(r).order, r))  # type: ignore[union-attr]  # wants() had a visit
            waiting.remove(r)
            self.staged.pop(r, None)
            self._set_goal(r, cell, 1)

    def _needs(self, r: int, cell: int) -> bool:
        """Whether robot r needs ``cell`` for its current visit."""
        return self.wants(r) == cell

    def _has_started(self, r: int, t: int) -> bool:
        s = self.started.get(r)
        return s is not None and s <= t

    def desire(self, r: int, t: int) -> None:
        """Robot r's next visit wants a cell: take it, wait for it, or take it from a robot that can yield."""
        want = self.wants(r)
        if want is None or self.goal[r] == want:
            return
        o = self.owner.get(want)
        if o is None:
            self._set_goal(r, want, 1)
            return
        if self._needs(o, want):
            vo, vr = self.visit(o), self.visit(r)
            assert vo is not None and vr is not None
            if self._has_started(o, t) or (vo.order, o) <= (vr.order, r):
                self._wait_for(r, want, t)
                return
            self._set_goal(r, want, 1)
            self._wait_for(o, want, t)  # o yields: it waits next to the cell for its turn
            return
        self._park(o, t, avoid=())
        self._set_goal(r, want, 1)

    def _pending_near(self, cell: int) -> int:
        """Pending tasks on the cells next to ``cell``."""
        return sum(self.pending_cells.get(v, 0) for v in self.neighbors[cell])

    def _wait_for(self, r: int, cell: int, t: int) -> None:
        """Robot r waits for ``cell``: in the queue of the cell, on a *staging* cell next to it
        (the nearest free cell that is nobody's goal, preferably no pending task's), so it can
        enter as soon as the cell is handed over to it."""
        line = self.waiting.setdefault(cell, [])
        if r not in line:
            line.append(r)
        if self.staged.get(r) == cell and self.goal[r] != cell:
            return
        stage = self._near(cell, exclude=self.goal[r])
        if stage is None:
            return  # nowhere to stage: it waits where it is
        self.staged[r] = cell
        if self.goal[r] == stage:
            return
        if self.record is not None:
            self.record.parked.append({"robot": self.names[r], "from": list(self.grid.xy(self.position(r, t))),
                                       "to": list(self.grid.xy(stage)), "for": list(self.grid.xy(cell))})
        self._set_goal(r, stage, 1)

    def _near(self, cell: int, exclude: int) -> int | None:
        """The nearest free cell to ``cell`` (breadth-first on the grid) that is nobody's goal but
        ``exclude``'s, preferably no pending task's cell; None if there is none within 64 cells."""
        seen = {cell}
        frontier = deque([(cell, 0)])
        fallback = None
        while frontier:
            u, d = frontier.popleft()
            if d > 64:
                break
            for v in self.neighbors[u]:
                if v in seen:
                    continue
                seen.add(v)
                free = v not in self.owner or v == exclude
                if free and self.pending_cells.get(v, 0) == 0:
                    return v
                if free and fallback is None:
                    fallback = v
                frontier.append((v, d + 1))
        return fallback

    def start_of(self, r: int, v: Visit) -> int | None:
        """When robot r's visit v starts on the current paths (None: not on its way to the cell yet,
        or its release is not known yet)."""
        rel = self.release.get(v.task)
        if rel is None or r in self.stalled or self.path[r][-1] != self.cell_of[v.task]:
            return None
        return max(self.arrival[r], rel, self.free[r])

    def _park(self, o: int, t: int, avoid: Sequence[int]) -> None:
        """Send robot o to a parking cell: the nearest (breadth-first, around robots resting for
        ever) free cell that is nobody's goal and not in ``avoid``, preferably no pending task's
        cell when o has nothing left to do (it may stay there long), any such cell otherwise
        (it comes back soon); if robots hem it in, the nearest such cell by grid distance."""
        here = self.position(o, t)
        avoid_set = set(avoid)
        settle = self.visit(o) is None

        def usable(c: int) -> bool:
            return c != here and c not in self.owner and c not in avoid_set

        choice = None
        seen = {here}
        frontier = deque([here])
        while frontier and choice is None:
            u = frontier.popleft()
            for v in self.neighbors[u]:
                if v in seen:
                    continue
                seen.add(v)
                rest = self.table.rests(v)
                if rest is not None and rest != o:
                    continue
                if usable(v) and (not settle or self.pending_cells.get(v, 0) == 0):
                    choice = v
                    break
                frontier.append(v)
        if choice is None:
            dist = self.heuristic(here)
            order = np.argsort(np.where(dist >= 0, dist, np.iinfo(np.int32).max), kind="stable")
            for c in order.tolist():
                if dist[c] < 0:
                    break
                if usable(c) and (choice is None or self.pending_cells.get(c, 0) == 0):
                    choice = c
                    if self.pending_cells.get(c, 0) == 0:
                        break
        if choice is None:
            raise _Stop(LifelongFailure(t, "stuck", f"step {t}: robot '{self.names[o]}' at {list(self.grid.xy(here))} "
                                        f"must make way for another robot and no free cell is left to park it",
                                        self.names[o], self.grid.xy(here)))
        if self.record is not None:
            self.record.parked.append({"robot": self.names[o], "from": list(self.grid.xy(here)),
                                       "to": list(self.grid.xy(choice))})
        self._set_goal(o, choice, 0)

    # ------------------------------------------------------------------ paths

    def _commit(self, r: int, t: int, cells: list[int]) -> None:
        line = self.path[r]
        if t < len(line):
            del line[t:]
        else:
            line.extend([line[-1]] * (t - len(line)))
        line.extend(cells)
        while len(line) > 1 and line[-1] == line[-2] and len(line) - 1 > t:
            line.pop()
        goal = self.goal[r]
        a = len(line) - 1
        while a > 0 and line[a - 1] == goal:
            a -= 1
        self.arrival[r] = a

    def _drain(self, t: int, stats: dict[str, int], protect: frozenset[int] = frozenset(),
               tries: int = UNBLOCK_TRIES) -> None:
        """Plan every queued robot, in queue order (parked ones first); ``tries`` bounds how deep
        robots may be parked to make way for robots that were parked to make way."""
        while self.queue:
            _, _, r = heapq.heappop(self.queue)
            self._sipp_one(r, t, stats, tries, protect)
            self._pace(t)

    def _sipp_one(self, r: int, t: int, stats: dict[str, int], tries: int, protect: frozenset[int] = frozenset()) -> None:
        """Plan robot r to its goal from step t around everyone else. A robot that finds no path
        keeps its committed path (others rely on it) and tries again at the next event
        (*stalled*), after robots resting in its way were parked (never those in ``protect``: the
        robots this one is making way for)."""
        goal = self.goal[r]
        here = self.position(r, t)
        dropped = self.table.release_from(r, t)
        self.counts["searches"] += 1
        try:
            cells = sipp(self.neighbors, self.table, here, t, goal, self.heuristic(goal), deadline=self.deadline,
                         cancel=self.cancel, stats=stats, clock=self.clock)
        except SippStopped as exc:
            self.table.restore(r, t, dropped)
            kind = "cancelled" if exc.reason == "cancel" else "timeout"
            raise _Stop(LifelongFailure(t, kind, f"step {t}: the path stage's time limit ran out while planning robot "
                                        f"'{self.names[r]}'" if kind == "timeout" else f"step {t}: cancelled",
                                        self.names[r])) from None
        if cells is None:
            self.counts["no_path"] += 1
            self.table.restore(r, t, dropped)
            line, blockers = self._blockers(r, here, goal, t) if tries > 0 else ([], [])
            blockers = [q for q in blockers if q not in protect]
            if blockers:
                for q in blockers:
                    self._park(q, t, avoid=line)
                self._drain(t, stats, protect | {r}, tries - 1)
                self._sipp_one(r, t, stats, tries - 1, protect)
                return
            self.stalled.add(r)
            return
        extra = len(cells) - 1 - int(self.heuristic(goal)[here])
        if self.detours and tries > 0 and extra > DETOUR_STEPS and extra > DETOUR_SHARE * (len(cells) - 1):
            # a long way round robots that only wait: ask them to step aside, then plan again
            line, blockers = self._blockers(r, here, goal, t)
            blockers = [q for q in blockers if q not in protect and self._can_yield(q)]
            if blockers:
                self.counts["detours"] += 1
                self.table.restore(r, t, dropped)
                for q in blockers:
                    self._park(q, t, avoid=line)
                self._drain(t, stats, protect | {r}, tries - 1)
                self._sipp_one(r, t, stats, 0, protect)
                return
        self.stalled.discard(r)
        self.table.add_path(r, cells, t)
        self._commit(r, t, cells)

    def _can_yield(self, q: int) -> bool:
        """Whether a resting robot may step aside for a detour: it has nothing left to do, is not
        at its next task's cell (waiting for a cell, parked), or that task waits for dependencies."""
        v = self.visit(q)
        if v is None or self.goal[q] != self.cell_of[v.task] or q in self.stalled:
            return True
        return v.task not in self.release

    def _blockers(self, r: int, here: int, goal: int, t: int) -> tuple[list[int], list[int]]:
        """A shortest path from ``here`` to ``goal`` around the robots at work (breadth-first), and
        the robots resting on it that have not started a task there (they can step aside)."""
        working = {self.goal[q] for q in self.active  # (a robot with nothing left to do is at work nowhere)
                   if q != r and self._has_started(q, t) and self.position(q, t) == self.goal[q]}
        prev = {here: here}
        frontier = deque([here])
        while frontier and goal not in prev:
            u = frontier.popleft()
            for v in self.neighbors[u]:
                if v not in prev and v not in working:
                    prev[v] = u
                    frontier.append(v)
        if goal not in prev:
            return [], []
        line = [goal]
        while line[-1] != here:
            line.append(prev[line[-1]])
        line.reverse()
        out = []
        for c in line:
            q = self.table.rests(c)
            if q is not None and q != r and q not in out:
                out.append(q)
        return line, out

    def _replan_joint(self, t: int, record: EventRecord) -> bool:
        """All robots together (the joint planner); False if it gave up (the caller falls back)."""
        assert self.joint is not None
        starts = [self.grid.xy(self.position(r, t)) for r in self.agents]
        goals = [self.grid.xy(self.goal[r]) for r in self.agents]
        holds = []
        for r in self.agents:
            s = self.started.get(r)
            v = self.visit(r)
            holds.append(max(0, s + v.duration - t) if s is not None and s <= t and v is not None else 0)
        events_left = max(self.total_tasks - len(self.task_end), 1)
        share = self.joint_share * max(self.deadline - self.clock(), 0.0) / events_left
        result = self.joint(starts, goals, holds, [self.names[r] for r in self.agents], share, self.cancel)
        record.expanded += int(result.get("expanded", 0))
        paths = result.get("paths")
        if paths is None:
            record.fallback = str(result.get("message", "the joint search found no paths in its share of the time"))
            return False
        for r, cells_xy in zip(self.agents, paths):
            cells = [self.grid.cell_id(c) for c in cells_xy]
            self.table.release_from(r, t)
        for r, cells_xy in zip(self.agents, paths):
            cells = [self.grid.cell_id(c) for c in cells_xy]
            self.table.add_path(r, cells, t)
            self._commit(r, t, cells)
        record.solver = str(result.get("algo", "cbs"))
        record.status = result.get("status")
        record.bound = result.get("bound")
        record.replanned = len(self.agents)
        return True

    # ------------------------------------------------------------------ the loop

    def _next_end(self) -> tuple[int, int] | None:
        best = None
        for r in self.active:
            v = self.visit(r)
            if v is None or self.goal[r] != self.cell_of[v.task]:
                continue
            s = self.start_of(r, v)
            if s is None:
                continue
            e = s + v.duration
            if best is None or (e, r) < best:
                best = (e, r)
        return best

    def _next_time(self, t: int) -> int | None:
        """The next event: a task's end, or, for a robot not yet on its way to its next cell
        (waiting for it, parked, stalled), the end of its current path (it may then move on).
        Stalled robots try again at every event."""
        end = self._next_end()
        best = end[0] if end is not None else None
        for r in self.active:
            v = self.visit(r)
            if v is None or (self.goal[r] == self.cell_of[v.task] and r not in self.stalled):
                continue
            arrive = len(self.path[r]) - 1
            if arrive > t and (best is None or arrive < best):
                best = arrive
        return best

    def _finish(self, r: int, t: int) -> None:
        v = self.visit(r)
        assert v is not None
        s = self.start_of(r, v)
        assert s is not None
        self.executed.append(Executed(v.task, r, v.cell, max(self.arrival[r], self.free[r]), self.release[v.task], s, t))
        self.task_end[v.task] = t
        c = self.cell_of[v.task]
        self.pending_cells[c] -= 1
        for d in self.dependants.get(v.task, []):
            self.missing[d] -= 1
            if self.missing[d] == 0:
                self.release[d] = max(self.task_end[x] for x in self.deps_of[d])
        self.k[r] += 1
        self.free[r] = t
        self.started[r] = None
        if self.visit(r) is None and self.clear_done and self.pending_cells.get(c, 0) + self._pending_near(c) > 0:
            self._park(r, t, avoid=())  # done: clear the work area for the robots still at work

    def _mark_started(self, t: int) -> None:
        for r in self.active:
            v = self.visit(r)
            if v is None or self.started[r] is not None or self.goal[r] != self.cell_of[v.task]:
                continue
            s = self.start_of(r, v)
            if s is not None and s <= t:
                self.started[r] = s

    def event(self, t: int, first: bool = False) -> None:
        t0 = self.clock()
        self.record = record = EventRecord(t, 0, self.mode if self.mode != "joint" else "cbs", 0.0)
        if first:
            # (the ignore: mypy cannot see that visit(r), tested, is the same when read)
            for r in sorted(self.agents, key=lambda r: (self.visit(r).order if self.visit(r) else 0.0, r)):  # type: ignore[union-attr]
                self.desire(r, t)
        for r in sorted(self.stalled):
            self.seq += 1
            heapq.heappush(self.queue, (2, self.seq, r))
        if self.queue:
            self.check(t)
            record.replanned = len({r for _, _, r in self.queue})
            done = False
            if self.mode == "joint":
                done = self._replan_joint(t, record)
                if done:
                    self.queue.clear()
            if not done:
                record.solver = "sipp"
                stats: dict[str, int] = {}
                self._drain(t, stats)
                record.expanded += stats.get("expanded", 0)
            record.runtime_s = self.clock() - t0
            self.events.append(record)
        self.record = None
        self._mark_started(t)

    def run(self, progress: Callable[[dict[str, Any]], None] | None) -> None:
        t = 0
        self.event(0, first=True)
        while len(self.task_end) < self.total_tasks:
            nxt = self._next_time(t)
            if nxt is None:
                raise _Stop(self._stuck(t))
            t = max(t, nxt)
            self._mark_started(t)
            for r in self.active:
                v = self.visit(r)
                while v is not None and self.goal[r] == self.cell_of[v.task]:
                    s = self.start_of(r, v)
                    if s is None or s + v.duration != t:
                        break
                    self._finish(r, t)
                    v = self.visit(r)
            self.active = [r for r in self.active if self.visit(r) is not None]
            for r in self.active:
                self.desire(r, t)
            self.event(t)
            self._pace(t)
            if progress is not None:
                progress({"event": "window", "time": t, "done": len(self.task_end), "tasks": self.total_tasks})

    def _pace(self, t: int) -> None:
        """Stop or resume asking robots to step aside for detours, by the pace (see the module docstring)."""
        now = self.clock()
        spent = now - self.started_at
        if spent <= 0.1 * (self.deadline - self.started_at):
            return
        left = self.deadline - now
        tasks_left = self.total_tasks - len(self.task_end)
        projected = spent / max(self.counts["searches"], 1) * SEARCHES_PER_TASK * tasks_left
        if self.task_end:
            projected = min(projected, spent * tasks_left / len(self.task_end))
        if self.detours and projected > SLOW * left:
            self.detours = False
            self.degraded_steps.append([t, None])
            if self.degraded is None:
                self.degraded = (f"the {tasks_left} tasks left at step {t} would not fit in the {left:.1f} s left "
                                 "at the pace so far")
        elif not self.detours and projected < FAST * left:
            self.detours = True
            self.degraded_steps[-1][1] = t

    def degraded_summary(self) -> str | None:
        """What the pace gave up, in words (None: nothing)."""
        if self.degraded is None:
            return None
        spans = [f"from step {a} to {b}" if b is not None else f"from step {a} on" for a, b in self.degraded_steps]
        more = f" and {len(spans) - 3} more times" if len(spans) > 3 else ""
        return f"detours were no longer shortened {', '.join(spans[:3])}{more} ({self.degraded})"

    def _stuck(self, t: int) -> LifelongFailure:
        waiting = [(r, self.wants(r)) for r in self.active]
        r, c = waiting[0]
        holder = self.owner.get(c) if c is not None else None
        why = f", held by robot '{self.names[holder]}'" if holder is not None and holder != r else ""
        return LifelongFailure(t, "stuck", f"step {t}: no task can start or end any more: robot '{self.names[r]}' "
                               f"waits for its cell {list(self.grid.xy(c)) if c is not None else None}{why}",
                               self.names[r], self.grid.xy(c) if c is not None else None)

    def timelines(self, names: Sequence[str], starts: Sequence[Sequence[int]]) -> list[list[Cell]]:
        out = []
        for r in range(len(names)):
            if r in self.path:
                line = list(self.path[r])
                while len(line) > 1 and line[-1] == line[-2]:
                    line.pop()
                out.append([self.grid.xy(c) for c in line])
            else:
                out.append([(int(starts[r][0]), int(starts[r][1]))])
        return out


def plan_lifelong(grid: Grid, names: Sequence[str], starts: Sequence[Sequence[int]], agents: Sequence[int],
                  visits: dict[int, list[Visit]], *, mode: str = "auto", joint_max_agents: int = 50,
                  joint: Callable[..., Any] | None = None, joint_share: float = 0.5, time_limit_s: float = 60.0,
                  cancel: Callable[[], bool] | None = None, progress: Callable[[dict[str, Any]], None] | None = None,
                  clock: Callable[[], float] = time.perf_counter) -> LifelongPlan:
    """Paths for every robot's visits (see the module docstring).

    ``names``/``starts`` cover every robot; ``agents`` are the robots that move (the others
    stand still on cells the caller blocked in ``grid``); ``visits[r]`` robot r's goals in
    order. ``joint(starts, goals, holds, names, time_limit_s, cancel) -> {"paths": [[(x, y), …]
    per agent] or None, "algo", "expanded", "message"}`` is the joint planner (the caller wires
    CBS/ECBS in); without it every event is prioritized. An event's part of the time is what
    remains ÷ the tasks left; the joint planner may use ``joint_share`` of it, the rest is the
    fallback's and the later events'. Never raises for a plan that cannot
    be carried out: the result carries a :class:`LifelongFailure`.
    """
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}, not {mode!r}")
    chosen = mode
    if mode == "auto":
        chosen = "joint" if joint is not None and len(agents) <= joint_max_agents else "prioritized"
    if chosen == "joint" and joint is None:
        raise ValueError("mode: joint needs a joint planner")
    t_start = clock()
    state = _Lifelong(grid, names, starts, agents, visits, mode=chosen, deadline=t_start + time_limit_s, cancel=cancel,
                      clock=clock, joint=joint, joint_share=joint_share)
    failure = None
    try:
        state.run(progress)
    except _Stop as stop:
        failure = stop.failure
    stats = {"mode": chosen, "events": len(state.events), "runtime_s": round(clock() - t_start, 4),
             "optimal_events": sum(1 for e in state.events if e.status == "optimal"),
             "fallbacks": sum(1 for e in state.events if e.fallback),
             "parked": sum(len(e.parked) for e in state.events),
             "expanded": sum(e.expanded for e in state.events), **state.counts}
    summary = state.degraded_summary()
    if summary is not None:
        stats["degraded"] = summary
        stats["degraded_steps"] = state.degraded_steps
    state.executed.sort(key=lambda e: (e.start, e.robot))
    return LifelongPlan(list(names), state.timelines(names, starts), state.executed, state.events, chosen, failure, stats)


__all__ = ["MODES", "EventRecord", "Executed", "LifelongFailure", "LifelongPlan", "Visit", "plan_lifelong"]
