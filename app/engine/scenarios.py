"""Construction scenarios: a generator of modular-construction sites, fleets and work packages.

:func:`generate` returns a scenario document (the format of :mod:`app.engine.profiles`,
accepted by :func:`~app.engine.profiles.load_scenario`) for a site where prefabricated
modules are set on a levelled pad, storey by storey:

* **Site** (:mod:`app.engine.site_plan`): buildings of module bays with a stair core,
  ringed by access roads, a yard with the robot depot and the laydown area, fenced zones.
  Cells of ``cell_size_m`` metres (2 m by default). All free cells are connected.
* **Fleet** (:data:`~app.engine.archetypes.ARCHETYPES`): the first seven robots cover the
  seven roles of :data:`~app.engine.archetypes.ROLE_ORDER` (crane, manipulator,
  transporter, pushing robot, survey drone or rover, anchoring robot, welding robot); the
  others are drawn with :data:`~app.engine.archetypes.ROLE_WEIGHTS`. Traits are drawn in
  the archetype's ranges; every robot has every attribute of
  :data:`~app.engine.archetypes.TRAITS` (default vocabulary, so no ``attributes`` are
  declared). Robots start on distinct depot cells.
* **Work package** (:data:`~app.engine.archetypes.TASK_TYPES`): per module, in build
  order, site survey (one per section of 6 bays) → level bay → transport module → place
  floor module → place wall panels → place roof cassette → fasten → weld joint (to the
  module west of it) → inspect. Modules are built storey by storey; a task depends on the
  previous phase of its module, the upper floor module on the fastened module below, a
  weld on both modules fastened, so ``depends_on`` always names earlier tasks and has no
  cycle. The stream is cut after exactly ``tasks`` tasks (the last module may be
  partial). A task type nobody in the fleet can do (a small fleet) is left out and its
  dependants inherit its dependencies. Task locations are distinct while the candidate
  cells of a bay last (crane pad for lifts, bay cells for ground work, a laydown slot for
  transport).

**Solvable by construction.** A task's fixed (set, boolean, ordinal) requirements are
those of its type; its number thresholds come from the site: module mass, reach from the
chosen pad cell to the bay centre (+1 m of slewing offset), hook height of the storey
(3 m a storey), the wind (lifts: the gust, welding and surveys: the mean). A *witness*
robot is drawn among the robots meeting the fixed requirements and as many thresholds as
any of them does; each threshold the witness misses is clipped to its value. So every
task has at least one robot meeting all its hard requirements, unless
``infeasible_tasks`` asks for some that nobody meets (one number requirement set beyond
every robot's value). Soft preferences (``"hard": false``) are added on top.

**Deterministic.** Everything is drawn from ``numpy.random.default_rng(seed)`` in a fixed
order; no global state. The same arguments give the same document.

**Cost.** O(robots · tasks) for the witnesses plus O(grid cells); 200 robots × 1000 tasks
take about 0.2 s.
"""

from __future__ import annotations

import copy
import math
import shlex
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .archetypes import (
    ARCHETYPES,
    FREE_TEXT,
    NUMBER_TRAITS,
    ROLE_ORDER,
    ROLE_WEIGHTS,
    TASK_TYPES,
    TRAITS,
    Archetype,
    meets_fixed,
)
from .arrays import FloatArray, IntArray
from .mapf.grid import Grid
from .profiles import DEFAULT_MAX_GRID_SIDE
from .site_plan import (
    LAYOUTS,
    MODULE_LENGTH_M,
    MODULE_WIDTH_M,
    Plan,
    Site,
    lay_out,
    module_cells,
    plan_buildings,
)

__all__ = ["BUNDLED", "KNOBS", "LAYOUTS", "WORK_PACKAGES", "Knobs", "ScenarioError", "generate", "knobs_from"]

Cell = tuple[int, int]
STOREY_HEIGHT_M = 3.0
SLEW_OFFSET_M = 1.0
MAX_ROBOTS = 5000
MAX_TASKS = 20000


# The bundled scenarios of app/engine/data and the arguments that regenerate them.
BUNDLED: dict[str, dict[str, Any]] = {
    "construction-30x60.json": {"robots": 30, "tasks": 60, "seed": 2025, "layout": "block", "free_text_tasks": 2},
}


class ScenarioError(ValueError):
    """A wrong argument of :func:`generate`; the message starts with its name."""


# --------------------------------------------------------------------------- knobs


@dataclass(frozen=True)
class Knobs:
    """The optional knobs of :func:`generate` (validated by :func:`knobs_from`)."""

    cell_size_m: float = 2.0
    storeys: int | None = None
    walls_per_module: int = 2
    wind_m_s: float | None = None
    free_text_tasks: int = 0
    infeasible_tasks: int = 0
    work_package: str = "full"
    name: str | None = None


WORK_PACKAGES = ("full", "chains")
CHAIN_TYPES = frozenset({"transport_module", "place_floor_module", "fasten_anchor", "weld_joint", "inspect"})

KNOBS: dict[str, str] = {
    "cell_size_m": "side of a grid cell in metres, 1 to 4 (default 2.0)",
    "storeys": "storeys of modules, 1 to 6 (default: drawn from 1 to 3)",
    "walls_per_module": "wall panels per module, 0 to 4 (default 2)",
    "wind_m_s": "mean wind speed in m/s, 0 to 25, gusts 1.5 times it (default: drawn from 2 to 8)",
    "free_text_tasks": "how many of the tasks are described only in words, with no requirements (default 0)",
    "infeasible_tasks": "how many structured tasks get a requirement no robot meets (default 0)",
    "work_package": "full: survey, levelling, transport, floor, walls, roof, fasten, weld, inspect per module; "
                    "chains: deliver → lift → fasten + weld → inspect per module, lifts stacking (default full)",
    "name": "site name (default <layout>-<robots>x<tasks>-s<seed>)",
}


def _whole(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= int(value) <= hi:
        raise ScenarioError(f"{name}: must be a whole number from {lo} to {hi}, got {value!r}")
    return int(value)


def _real(name: str, value: Any, lo: float, hi: float) -> float:
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if not ok or not math.isfinite(value) or not lo <= float(value) <= hi:
        raise ScenarioError(f"{name}: must be a number from {lo:g} to {hi:g}, got {value!r}")
    return float(value)


def knobs_from(tasks: int, raw: dict[str, Any]) -> Knobs:
    """Validate keyword knobs (None means the default); raises :class:`ScenarioError`."""
    unknown = sorted(set(raw) - set(KNOBS))
    if unknown:
        raise ScenarioError(f"{unknown[0]}: unknown knob (known: {', '.join(KNOBS)})")
    given = {k: v for k, v in raw.items() if v is not None}
    out: dict[str, Any] = {}
    if "cell_size_m" in given:
        out["cell_size_m"] = _real("cell_size_m", given["cell_size_m"], 1.0, 4.0)
    if "storeys" in given:
        out["storeys"] = _whole("storeys", given["storeys"], 1, 6)
    if "walls_per_module" in given:
        out["walls_per_module"] = _whole("walls_per_module", given["walls_per_module"], 0, 4)
    if "wind_m_s" in given:
        out["wind_m_s"] = _real("wind_m_s", given["wind_m_s"], 0.0, 25.0)
    if "free_text_tasks" in given:
        out["free_text_tasks"] = _whole("free_text_tasks", given["free_text_tasks"], 0, tasks)
    if "infeasible_tasks" in given:
        out["infeasible_tasks"] = _whole("infeasible_tasks", given["infeasible_tasks"], 0, tasks - out.get("free_text_tasks", 0))
    if "work_package" in given:
        if given["work_package"] not in WORK_PACKAGES:
            raise ScenarioError(f"work_package: must be one of {', '.join(WORK_PACKAGES)}, got {given['work_package']!r}")
        out["work_package"] = given["work_package"]
    if "name" in given:
        name = given["name"]
        if not isinstance(name, str) or not name.strip() or len(name) > 200:
            raise ScenarioError(f"name: must be a non-empty text of at most 200 characters, got {name!r}")
        out["name"] = name.strip()
    return Knobs(**out)


# --------------------------------------------------------------------------- drawing values


def _round(value: float, step: float) -> float | int:
    """``value`` rounded to a multiple of ``step``; an int when ``step`` is whole."""
    if step >= 1 and float(step).is_integer():
        return int(round(value / step) * step)
    digits = max(0, -math.floor(math.log10(step)) + 1)
    return round(round(value / step) * step, digits)


def _draw(rng: np.random.Generator, lo: float, hi: float, step: float) -> float | int:
    """Uniform on ``[lo, hi]``, rounded to ``step`` (one draw from ``rng``)."""
    value = _round(lo + (hi - lo) * float(rng.random()), step)
    return min(max(value, _round(lo, step)), _round(hi, step))


def _pick(rng: np.random.Generator, options: Sequence[tuple[str, float]]) -> str:
    probs = np.array([p for _, p in options], dtype=float)
    return options[int(rng.choice(len(options), p=probs / probs.sum()))][0]


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


# --------------------------------------------------------------------------- fleet


def _profile(rng: np.random.Generator, arch: Archetype) -> dict[str, Any]:
    caps: dict[str, Any] = {name: _draw(rng, *arch.numbers[name]) for name in NUMBER_TRAITS}
    caps["terrain"] = _pick(rng, arch.terrain)

    def names(always: tuple[str, ...], maybe: tuple[tuple[str, float], ...]) -> list[str]:
        return list(always) + [n for n, p in maybe if rng.random() < p]

    caps["tools"] = names(arch.tools, arch.tools_maybe)
    caps["sensors"] = names(arch.sensors, arch.sensors_maybe)
    caps["certifications"] = names(arch.certifications, arch.certifications_maybe)
    caps["anchoring"] = bool(rng.random() < arch.anchoring)
    caps["outdoor"] = bool(rng.random() < arch.outdoor)
    return {name: caps[name] for name in TRAITS}


def _fleet(rng: np.random.Generator, robots: int) -> list[dict[str, Any]]:
    """Robot entries without ``start``: names ``<prefix>-NN`` counted per archetype."""
    roles = list(ROLE_ORDER[:robots])
    if robots > len(ROLE_ORDER):
        keys = list(ROLE_WEIGHTS)
        p = np.array([ROLE_WEIGHTS[k] for k in keys])
        roles += [keys[i] for i in rng.choice(len(keys), size=robots - len(ROLE_ORDER), p=p / p.sum())]
    counters: dict[str, int] = {}
    fleet = []
    for role in roles:
        arch = ARCHETYPES[("survey_drone" if rng.random() < 0.5 else "survey_rover") if role == "survey" else role]
        counters[arch.prefix] = counters.get(arch.prefix, 0) + 1
        caps = _profile(rng, arch)
        description = (
            f"{arch.label} ({arch.summary}): {caps['payload_kg']:g} kg payload, {caps['reach_m']:g} m reach, "
            f"{caps['lift_height_m']:g} m lift height, {caps['precision_mm']:g} mm precision, "
            f"works in wind up to {caps['max_wind_m_s']:g} m/s."
        )
        fleet.append({"name": f"{arch.prefix}-{counters[arch.prefix]:02d}", "type": arch.key, "capabilities": caps,
                      "description": description})
    return fleet


# --------------------------------------------------------------------------- the task stream


@dataclass
class Stub:
    """A task in build order, before it has a location and requirements."""

    kind: str
    name: str
    bay: int
    level: int = 0
    module: int = -1  # index into the module list
    wall: int = 0
    partner: int = -1  # the module a weld joins to
    depends_on: list[str] = field(default_factory=list)


def _stream(plan: Plan, n_modules: int, walls: int, available: set[str], limit: int) -> tuple[list[Stub], list[tuple[int, int]]]:
    """At most ``limit`` stubs in build order, and the modules as ``(bay, level)``.

    Module m sits in bay ``m mod bays`` on storey ``m div bays``. A stub of a type not in
    ``available`` is dropped; whoever depends on it depends on its dependencies instead.
    """
    out: list[Stub] = []
    resolved: dict[str, list[str]] = {}
    slot: dict[tuple[int, int], int] = {}
    surveyed: set[int] = set()
    modules: list[tuple[int, int]] = []

    def emit(stub: Stub, deps: Iterable[str]) -> bool:
        flat = list(dict.fromkeys(d for name in deps for d in resolved[name]))
        if stub.kind in available:
            stub.depends_on = flat
            out.append(stub)
            resolved[stub.name] = [stub.name]
        else:
            resolved[stub.name] = flat
        return len(out) >= limit

    def mod(m: int) -> str:
        return f"M{m + 1:03d}"

    for m in range(n_modules):
        level, b = divmod(m, len(plan.bays))
        bay = plan.bays[b]
        modules.append((b, level))
        slot[(b, level)] = m
        survey, levelled = f"Site survey S{bay.section + 1}", f"Level bay {bay.name}"
        if level == 0 and bay.section not in surveyed:
            surveyed.add(bay.section)
            if emit(Stub("site_survey", survey, b), []):
                break
        if level == 0 and emit(Stub("level_ground", levelled, b), [survey]):
            break
        base = [levelled] if level == 0 else [f"Fasten {mod(slot[(b, level - 1)])}"]
        transport, floor = f"Transport module {mod(m)}", f"Place floor module {mod(m)}"
        if emit(Stub("transport_module", transport, b, level, m), base if level == 0 else []):
            break
        if emit(Stub("place_floor_module", floor, b, level, m), [transport] + base):
            break
        wall_names = [f"Place wall panel {mod(m)}-W{k + 1}" for k in range(walls)]
        if any(emit(Stub("place_wall_panel", name, b, level, m, wall=k), [floor]) for k, name in enumerate(wall_names)):
            break
        roof, fasten = f"Place roof cassette {mod(m)}", f"Fasten {mod(m)}"
        if emit(Stub("place_roof", roof, b, level, m), wall_names or [floor]):
            break
        if emit(Stub("fasten_anchor", fasten, b, level, m), [roof]):
            break
        checks = [fasten]
        if bay.left is not None:
            partner = slot[(bay.left, level)]
            weld = f"Weld joint {mod(partner)}/{mod(m)}"
            checks.append(weld)
            if emit(Stub("weld_joint", weld, b, level, m, partner=partner), [fasten, f"Fasten {mod(partner)}"]):
                break
        if emit(Stub("inspect", f"Inspect {mod(m)}", b, level, m), checks):
            break
    return out, modules


def _modules_for(plan_of: Callable[[int], list[Stub]], structured: int) -> int:
    """Fewest modules whose stream reaches ``structured`` tasks, by binary search. Every
    module gives at least one task (the fleet's first robot is a crane, which can set
    floors), so ``structured`` modules always do. O(log(tasks) · tasks)."""
    lo, hi = 1, max(1, structured)
    while lo < hi:
        mid = (lo + hi) // 2
        if len(plan_of(mid)) >= structured:
            hi = mid
        else:
            lo = mid + 1
    return lo


# --------------------------------------------------------------------------- requirements


@dataclass
class _Claims:
    """Task cells: the first free unclaimed candidate, else the first free one."""

    site: Site
    used: set[Cell] = field(default_factory=set)

    def claim(self, candidates: Iterable[Cell]) -> Cell:
        free = [c for c in candidates if self.site.is_free(c)]
        for c in free:
            if c not in self.used:
                self.used.add(c)
                return c
        return free[0]


@dataclass
class _Fleet:
    """The robots' number traits as a matrix (robots × :data:`NUMBER_TRAITS`) for the witnesses."""

    robots: list[dict[str, Any]]
    traits: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.traits = np.array([[r["capabilities"][a] for a in NUMBER_TRAITS] for r in self.robots],
                               dtype=float).reshape(-1, len(NUMBER_TRAITS))

    def value(self, robot: int, attr: str) -> float | int:
        value: float | int = self.robots[robot]["capabilities"][attr]
        return value


def _thresholds(rng: np.random.Generator, fleet: _Fleet, pool: IntArray,
                targets: list[tuple[str, str, float, float]]) -> dict[str, dict[str, float | int]]:
    """Number requirements ``{attr: {"min"|"max": v}}`` for ``(attr, bound, value, step)``.

    The witness is drawn among the robots of ``pool`` that meet the most targets (all of
    them, where some robot does); a target it misses is clipped to its value. O(|pool|).
    """
    wanted = [(attr, bound, _round(value, step)) for attr, bound, value, step in targets]
    met = np.zeros(len(pool), dtype=int)
    for attr, bound, value in wanted:
        column = fleet.traits[pool, NUMBER_TRAITS.index(attr)]
        met += (column >= value) if bound == "min" else (column <= value)
    best = pool[met == met.max()]
    witness = int(best[int(rng.integers(len(best)))])
    out: dict[str, dict[str, float | int]] = {}
    for attr, bound, value in wanted:
        have = fleet.value(witness, attr)
        out[attr] = {bound: value if (have >= value if bound == "min" else have <= value) else have}
    return out


def _pad_cells(site: Site, bay_index: int) -> list[Cell]:
    """The bay's crane pad, then road cells beside it (east and west), nearest first."""
    bay = site.plan.bays[bay_index]
    xs = sorted({c[0] for c in bay.pad})
    rows = list(dict.fromkeys(c[1] for c in bay.pad))
    beside = [(x, y) for d in range(1, bay.rect.w + 1) for y in rows for x in (xs[0] - d, xs[-1] + d)]
    return bay.pad + beside


def _work_package(rng: np.random.Generator, site: Site, stubs: list[Stub], modules: list[tuple[int, int]],
                  fleet: _Fleet, pools: dict[str, IntArray], wind: float, gust: float, cell: float,
                  claims: _Claims) -> list[dict[str, Any]]:
    """The task entries of the stubs: location, requirements, duration, priority, description."""
    plan = site.plan
    payload_cap = [max(fleet.value(int(i), "payload_kg") for i in pools[k])
                   for k in ("transport_module", "place_floor_module") if len(pools[k])]
    mass = [min([_draw(rng, 2500, 8000, 100)] + payload_cap) for _ in modules]
    tasks = []
    for stub in stubs:
        t = TASK_TYPES[stub.kind]
        bay = plan.bays[stub.bay]
        cells = bay.cells_by_centre()
        fields: dict[str, Any] = {"bay": bay.name, "storey": stub.level + 1, "module": f"M{stub.module + 1:03d}",
                                  "wall": f"W{stub.wall + 1}"}
        targets: list[tuple[str, str, float, float]]
        text = t.text
        if stub.kind == "site_survey":
            section = plan.sections[bay.section]
            loc = claims.claim(_pad_cells(site, section[0]))
            targets = [("endurance_h", "min", _draw(rng, 0.3, 1.0, 0.1), 0.1), ("max_wind_m_s", "min", wind, 0.5)]
            fields.update(section=f"S{bay.section + 1}", bays=_plural(len(section), "bay"))
        elif stub.kind == "level_ground":
            loc = claims.claim(cells)
            targets = [("pushing_force_kn", "min", _draw(rng, 20, 80, 5), 5), ("precision_mm", "max", _draw(rng, 15, 30, 5), 5)]
        elif stub.kind == "transport_module":
            loc = claims.claim([site.laydown[stub.module]])
            targets = [("payload_kg", "min", mass[stub.module], 100)]
        elif stub.kind in ("place_floor_module", "place_roof") or (stub.kind == "place_wall_panel" and stub.level > 0):
            loc = claims.claim(_pad_cells(site, stub.bay))
            if stub.kind == "place_floor_module":
                load = mass[stub.module]
            else:
                load = _draw(rng, 800, 3000, 100) if stub.kind == "place_roof" else _draw(rng, 300, 1200, 50)
            hook = STOREY_HEIGHT_M * stub.level + {"place_floor_module": 1.5, "place_roof": 3.5, "place_wall_panel": 2.8}[stub.kind]
            reach = math.dist(loc, bay.rect.center) * cell + SLEW_OFFSET_M
            targets = [("payload_kg", "min", load, 50), ("reach_m", "min", reach, 0.5), ("lift_height_m", "min", hook, 0.5),
                       ("max_wind_m_s", "min", gust, 0.5)]
            if stub.kind == "place_wall_panel":
                targets.append(("precision_mm", "max", _draw(rng, 5, 15, 1), 1))
                text = "Lift wall panel {wall} of {module} ({payload_kg:g} kg) to storey {storey} of bay {bay} from the crane pad."
        elif stub.kind == "place_wall_panel":
            side = bay.rect.x if stub.wall % 2 == 0 else bay.rect.x + bay.rect.w - 1
            loc = claims.claim([c for c in cells if c[0] == side] + cells)
            targets = [("payload_kg", "min", _draw(rng, 300, 1200, 50), 50), ("reach_m", "min", _draw(rng, 1.5, 3.0, 0.1), 0.1),
                       ("lift_height_m", "min", 2.8, 0.1), ("precision_mm", "max", _draw(rng, 5, 15, 1), 1)]
        elif stub.kind == "fasten_anchor":
            r = bay.rect
            loc = claims.claim([(r.x, r.y), (r.x + r.w - 1, r.y + r.h - 1), (r.x + r.w - 1, r.y), (r.x, r.y + r.h - 1)] + cells)
            targets = [("reach_m", "min", _draw(rng, 1.0, 2.5, 0.1), 0.1), ("precision_mm", "max", _draw(rng, 2, 5, 0.5), 0.5)]
            fields["onto"] = "the foundation anchors" if stub.level == 0 else "the module below"
        elif stub.kind == "weld_joint":
            west = plan.bays[modules[stub.partner][0]]
            west_edge = [c for c in west.cells_by_centre() if c[0] == west.rect.x + west.rect.w - 1]
            loc = claims.claim([c for c in cells if c[0] == bay.rect.x] + west_edge + cells)
            targets = [("precision_mm", "max", _draw(rng, 1.0, 2.0, 0.1), 0.1), ("max_wind_m_s", "min", wind, 0.5)]
            fields["partner"] = f"M{stub.partner + 1:03d}"
        else:  # inspect
            loc = claims.claim(cells)
            targets = [("precision_mm", "max", _draw(rng, 10, 25, 1), 1)]
        hard = _thresholds(rng, fleet, pools[stub.kind], targets)
        fields.update({attr: next(iter(req.values())) for attr, req in hard.items()})
        tasks.append({
            "name": stub.name, "type": stub.kind, "location": list(loc),
            "duration": int(rng.integers(t.duration[0], t.duration[1] + 1)),
            "priority": t.priority + int(rng.integers(-1, 2)),
            "depends_on": stub.depends_on,
            "requirements": {**hard, **copy.deepcopy(t.fixed), **copy.deepcopy(t.soft)},  # no shared objects
            "description": text.format(**fields),
        })
    return tasks


def _make_infeasible(rng: np.random.Generator, tasks: list[dict[str, Any]], fleet: list[dict[str, Any]], count: int) -> None:
    """Set one hard number requirement of ``count`` drawn tasks beyond every robot's value
    (the first in the task's order: a min to 1.25 × the fleet's largest value + 1, a max
    to half the fleet's smallest)."""
    for i in sorted(int(i) for i in rng.choice(len(tasks), size=count, replace=False)):
        task = tasks[i]
        attr, req = next((a, r) for a, r in task["requirements"].items()
                         if a in NUMBER_TRAITS and isinstance(r, dict) and r.get("hard", True))
        values = [r["capabilities"][attr] for r in fleet]
        if "min" in req:
            req["min"] = _round(max(values) * 1.25 + 1, 0.1)
        else:
            req["max"] = _round(min(values) * 0.5, 0.01)
        task["description"] += f" It needs more {attr} than any robot on site has."


def _free_text(rng: np.random.Generator, site: Site, stubs: list[Stub], modules: list[tuple[int, int]], gust: float,
               count: int, claims: _Claims) -> list[dict[str, Any]]:
    """``count`` tasks with a description and no requirements (:data:`FREE_TEXT` in turn)."""
    started = sorted({s.module for s in stubs if s.module >= 0}) or [0]
    every_bay = [c for b in site.plan.bays for c in b.cells_by_centre()]
    out = []
    for k in range(count):
        kind, text, priority = FREE_TEXT[k % len(FREE_TEXT)]
        pair = sorted({started[int(i)] for i in rng.integers(len(started), size=2)})
        a = pair[0]
        bay = site.plan.bays[modules[a][0]]
        if kind == "site_survey":
            loc = claims.claim([(x, site.top) for x in range(1, site.width - 1)])
        elif kind == "transport_module":
            loc = claims.claim(site.laydown[::-1] + every_bay)
        else:
            loc = claims.claim(bay.cells_by_centre() + every_bay)
        names = " and ".join(f"M{m + 1:03d}" for m in pair)
        out.append({
            "name": f"Request {k + 1}", "type": kind, "location": list(loc),
            "duration": int(rng.integers(5, 21)), "priority": priority, "depends_on": [], "requirements": {},
            "description": text.format(modules=names, module=f"M{a + 1:03d}", bay=bay.name, gust=_round(max(1.6 * gust, 15.0), 0.5)),
        })
    return out


# --------------------------------------------------------------------------- the generator


def generate(robots: int, tasks: int, seed: int, layout: str = "block", **knobs: Any) -> dict[str, Any]:
    """A modular-construction scenario document with ``robots`` robots and ``tasks`` tasks.

    ``layout`` is one of :data:`LAYOUTS`; ``knobs`` are described in :data:`KNOBS` (None
    means the default). Raises :class:`ScenarioError` whose message starts with the name
    of the wrong argument. Deterministic per arguments; see the module docstring.
    """
    robots = _whole("robots", robots, 1, MAX_ROBOTS)
    tasks = _whole("tasks", tasks, 1, MAX_TASKS)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ScenarioError(f"seed: must be a whole number ≥ 0, got {seed!r}")
    if layout not in LAYOUTS:
        raise ScenarioError(f"layout: {layout!r} is not one of {', '.join(LAYOUTS)}")
    kn = knobs_from(tasks, knobs)
    rng = np.random.default_rng(int(seed))

    fleet = _fleet(rng, robots)
    pools = {k: np.array([i for i, r in enumerate(fleet) if meets_fixed(r["capabilities"], t.fixed)], dtype=int)
             for k, t in TASK_TYPES.items()}
    available = {k for k, pool in pools.items() if len(pool)}
    if kn.work_package == "chains":
        available &= CHAIN_TYPES
    storeys = kn.storeys if kn.storeys is not None else int(rng.integers(1, 4))
    wind = kn.wind_m_s if kn.wind_m_s is not None else _draw(rng, 2.0, 8.0, 0.5)
    gust = _round(1.5 * wind, 0.5)
    mw, md = module_cells(kn.cell_size_m)
    road = 2 if layout == "infill" else 3
    structured = tasks - kn.free_text_tasks

    def stubs_for(n_modules: int, plan: Plan | None = None) -> tuple[list[Stub], list[tuple[int, int]]]:
        plan = plan or plan_buildings(layout, math.ceil(n_modules / storeys), mw, md, road)
        return _stream(plan, n_modules, kn.walls_per_module, available, max(structured, 1))

    n_modules = _modules_for(lambda n: stubs_for(n)[0], structured)
    n_bays = math.ceil(n_modules / storeys)
    site = lay_out(rng, layout, n_bays, robots, n_modules, kn.cell_size_m)
    if max(site.width, site.height) > DEFAULT_MAX_GRID_SIDE:
        raise ScenarioError(f"tasks: the site would be {site.width}×{site.height} cells, more than {DEFAULT_MAX_GRID_SIDE} a side")
    stubs, modules = stubs_for(n_modules, site.plan)
    stubs = stubs[:structured]

    claims = _Claims(site)
    doc_tasks = _work_package(rng, site, stubs, modules, _Fleet(fleet), pools, wind, gust, kn.cell_size_m, claims)
    if kn.infeasible_tasks:
        _make_infeasible(rng, doc_tasks, fleet, kn.infeasible_tasks)
    doc_tasks += _free_text(rng, site, stubs, modules, gust, kn.free_text_tasks, claims)
    order = rng.permutation(robots)
    doc_robots = [{"name": r["name"], "type": r["type"], "start": list(site.depot[int(order[k])]),
                   "capabilities": r["capabilities"], "description": r["description"]} for k, r in enumerate(fleet)]

    given = [k for k in KNOBS if knobs.get(k) is not None]  # canonical order and values: one text per scenario
    command = f"hvbta scenario generate --robots {robots} --tasks {tasks} --seed {seed} --layout {layout}" + "".join(
        f" --{k.replace('_', '-')} {shlex.quote(format(getattr(kn, k), 'g') if isinstance(getattr(kn, k), float) else str(getattr(kn, k)))}"
        for k in given)
    buildings = len(site.plan.buildings)
    description = (
        f"Modular construction, layout '{layout}': {_plural(n_modules, 'module')} ({MODULE_WIDTH_M:g} m × {MODULE_LENGTH_M:g} m) "
        f"in {_plural(n_bays, 'bay')} over {_plural(storeys, 'storey')} on {_plural(buildings, 'building')}; "
        f"cells of {kn.cell_size_m:g} m. Wind {wind:g} m/s gusting {gust:g} m/s. "
        f"Fenced zones: {', '.join(sorted({k for k, _ in site.fenced})) or 'none'}. Generated by: {command}."
    )
    document = {
        "site": {"name": kn.name or f"{layout}-{robots}x{tasks}-s{seed}", "width": site.width, "height": site.height,
                 "obstacles": [list(c) for c in sorted(site.obstacles, key=lambda c: (c[1], c[0]))],
                 "cell_size_m": kn.cell_size_m, "description": description},
        "attributes": {},
        "robots": doc_robots,
        "tasks": doc_tasks,
    }
    _check_connected(site, [r["start"] for r in doc_robots] + [t["location"] for t in doc_tasks])
    return document


def _check_connected(site: Site, cells: Sequence[Sequence[int]]) -> None:
    """Raise if a robot start or task cell cannot reach the first one (a generator bug)."""
    grid = Grid(site.width, site.height, site.obstacles)
    dist = grid.distances_from(grid.cell_id(cells[0]))
    cut_off = [list(c) for c in cells if dist[grid.cell_id(c)] < 0]
    if cut_off:
        raise RuntimeError(f"generator bug: cells {cut_off[:5]} are cut off from {list(cells[0])}")
