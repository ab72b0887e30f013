"""The rule-based Suitability Matrix: robots × tasks in [0, 1] (paper, section III.B).

For every robot *i* and task *j* the rules compare the robot's Capability Profile with
the task's Task Description, one requirement at a time, and combine the requirements
into one score.

**One requirement** gets a *fit* in [0, 1] from its attribute's kind
(:mod:`app.engine.capabilities`; each kind's module states its rule):

* a failed **hard** requirement makes the whole cell 0 (infeasible);
* a failed **soft** requirement has fit ``soft_miss_fit`` (0.25): it lowers the score;
* a passed **number** or **ordinal** requirement scores its *relative headroom* ``h``
  on the :class:`MarginCurve`: just meeting it (``h = 0``) gives 0.8, comfortable
  headroom (``h ≥ 0.25``) gives 1.0, and gross over-qualification costs a little: above
  ``h = 1`` (twice what is needed) the fit falls linearly to 0.85 at ``h = 4`` and stays
  there. So the most capable robot is not the best choice for everything (the paper:
  "not relying on the most capable agents"). For ``min`` the headroom is
  ``(value − min) / |min|``, for ``max`` it is ``(max − value) / |max|`` (a bound of 0
  uses 1 unit as the scale); with both bounds (a range) the smaller fit counts and there
  is no over-qualification. For ordinal
  attributes ``h`` is the number of levels above the bound divided by the number of
  steps of the scale (``levels − 1``); ``equals`` passes with fit 1.0.
* a passed **set** or **boolean** requirement has fit 1.0 (no notion of headroom).

A robot that does not state a declared attribute fails a requirement on it: no number,
a level below every level, the empty set, false. The rules assume nothing.

**How far a cell misses** (:meth:`SuitabilityMatrix.shortfall`): each kind gives a
requirement a signed normalised *margin* (≥ 0 passes, −1 misses wholly); a cell's
shortfall is the sum of ``−margin`` (clipped to [0, 1]) over its failed hard requirements,
so misses on different kinds compare: 11.5 m/s against ``min 12`` misses by 0.04, a
missing sensor of two by 0.5.

**The cell score** is the weighted mean of the fits over the task's requirements
(weights from the Task Description, default 1), or 0 if a hard requirement fails.
A task without requirements and without a description can be done by anyone: every
robot scores ``no_requirements_score`` (0.8, "meets").

**Undetermined cells.** The rules cannot judge a requirement on an attribute nobody
declared or on a ``text`` attribute, a task described only in words (no requirements,
a ``description``), or a robot capability nobody declared. Such a cell (unless a hard
requirement the rules *can* judge already fails: then it is 0 and decided) is
*undetermined*; :meth:`SuitabilityMatrix.components` lists the components in question
for the LLM stage (paper, section III.C), :meth:`SuitabilityMatrix.with_llm_scores`
puts the LLM's answers in, and :meth:`SuitabilityMatrix.with_llm_fallbacks` says why the
cells it could not score kept the fallback (``llm_fallback`` in the cell).

**Fallback without an LLM** (rule ``"keyword-match"``, flagged ``"source": "fallback"``
in the cell): every task component in question gets fit 0.5 (neutral) plus 0.15 for each
keyword it shares with the robot's profile, at most two (so 0.5, 0.65 or 0.8); keywords
are the lower-case words of three letters or more, minus a few stop words, with a
trailing ``ing``, ``ed`` or ``s`` removed, taken from the component (attribute name,
requirement text, or the task's name, type and description) and from the robot's
profile (type, description, names of its capabilities that are not false, set values
and text values). A robot's undeclared capability is left out of the fallback score
(the rules score stands) but still flags the cell.

**Numbers** are compared in float32 with a relative tolerance of 10⁻⁶ (so ``"0.4 t"``
meets ``min 400 kg``). **Complexity.** Requirements are evaluated per attribute as numpy blocks
(robots × tasks that name the attribute) by the attribute's kind, O(n_r · Σ_j |requirements_j|)
with no Python loop over cells. Explanations (:meth:`SuitabilityMatrix.cell`) are built on demand by
evaluating the same block functions on one robot and one task.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix

from .arrays import AnyFloatArray, BoolArray, FloatArray, IntArray
from .capabilities import Arrays, CapabilityKind, Requirement, kind_of
from .capabilities.text import UndeterminedRequirement
from .profiles import Scenario

# --------------------------------------------------------------------------- rules


@dataclass(frozen=True)
class MarginCurve:
    """Fit of a passed number/ordinal requirement as a function of relative headroom ``h ≥ 0``.

    ``fit(h) = just_meets + (1 − just_meets) · min(h / comfortable, 1)`` up to
    ``over_start``; beyond it the fit falls linearly to ``over_fit`` at ``over_full``
    and stays there. Defaults: 0.8 at h = 0, 1.0 from h = 0.25 to h = 1, 0.85 from h = 4.
    """

    just_meets: float = 0.8
    comfortable: float = 0.25
    over_start: float = 1.0
    over_full: float = 4.0
    over_fit: float = 0.85

    def __post_init__(self) -> None:
        if not (0 < self.just_meets <= 1 and 0 < self.over_fit <= 1):
            raise ValueError("just_meets and over_fit must be in (0, 1]")
        if not (0 < self.comfortable <= self.over_start < self.over_full):
            raise ValueError("need 0 < comfortable ≤ over_start < over_full")

    def fit(self, h: AnyFloatArray) -> AnyFloatArray:
        """The piecewise-linear curve through (0, just_meets), (comfortable, 1), (over_start, 1),
        (over_full, over_fit), flat beyond, computed in ``h``'s float type as
        ``min(1 − (1 − just_meets)·max(1 − h/comfortable, 0), max(1 − k·max(h − over_start, 0), over_fit))``
        (exactly 1 on the plateau; values for h < 0 are not used)."""
        h = np.asarray(h)
        if h.dtype.kind != "f":
            h = h.astype(np.float64)
        t = h.dtype.type
        rise = h * t(-1.0 / self.comfortable)
        rise += t(1.0)
        np.maximum(rise, t(0.0), out=rise)
        rise *= t(-(1.0 - self.just_meets))
        rise += t(1.0)
        fall = h - t(self.over_start)
        np.maximum(fall, t(0.0), out=fall)
        fall *= t(-(1.0 - self.over_fit) / (self.over_full - self.over_start))
        fall += t(1.0)
        np.maximum(fall, t(self.over_fit), out=fall)
        fit: AnyFloatArray = np.minimum(rise, fall, out=rise)
        return fit


@dataclass(frozen=True)
class SuitabilityRules:
    """The documented constants of the rules (see the module docstring)."""

    curve: MarginCurve = field(default_factory=MarginCurve)
    soft_miss_fit: float = 0.25
    no_requirements_score: float = 0.8
    fallback_neutral: float = 0.5
    fallback_per_keyword: float = 0.15
    fallback_max_keywords: int = 2

    def __post_init__(self) -> None:
        for name in ("soft_miss_fit", "no_requirements_score", "fallback_neutral"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
        if self.fallback_neutral + self.fallback_per_keyword * self.fallback_max_keywords > 1:
            raise ValueError("fallback_neutral + fallback_per_keyword · fallback_max_keywords must be ≤ 1")


DEFAULT_RULES = SuitabilityRules()

# --------------------------------------------------------------------------- keywords

_STOP = frozenset(
    "the and for with from that this these those into onto over under before after while are was were "
    "has have had its their them they you your our not all any can will must should may per each "
    "one two three task robot site use used using able".split()
)
_WORD = re.compile(r"[a-z0-9]+")


def keywords(text: str) -> set[str]:
    """The keywords of ``text`` (the fallback rule's tokeniser, see the module docstring)."""
    out: set[str] = set()
    for word in _WORD.findall(text.lower().replace("_", " ")):
        if len(word) < 3 or word in _STOP or word.isdigit():
            continue
        for suffix in ("ing", "ed", "s"):
            if word.endswith(suffix) and len(word) - len(suffix) >= 3:
                word = word[: -len(suffix)]
                break
        out.add(word)
    return out


def _text_of(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        return " ".join(_text_of(v) for k, v in value.items() if k not in ("hard", "weight"))
    if isinstance(value, (list, tuple, set, frozenset)):
        return " ".join(_text_of(v) for v in value)
    return ""


def robot_keywords(robot: Any, capabilities: Mapping[str, Any]) -> set[str]:
    """The keywords of a robot's profile: type, description, capabilities that are not false, set and text values."""
    words = keywords(f"{robot.type} {robot.description}")
    for name, value in capabilities.items():
        if value is False:
            continue
        words |= keywords(name)
        if isinstance(value, (str, frozenset, list, tuple)):
            words |= keywords(_text_of(value))
    return words


# --------------------------------------------------------------------------- blocks


@dataclass
class _Block:
    """All requirements on one attribute: the tasks naming it (ascending), its kind and the kind's arrays."""

    attribute: str
    kind: CapabilityKind[Any, Any]
    tasks: IntArray  # (k,) task indices
    reqs: list[Requirement]
    hard: BoolArray  # (k,)
    weight: FloatArray  # (k,)
    arrays: Arrays
    robots: Arrays  # the robots' arrays (first axis: every robot of the scenario)

    def _slices(self, rows: slice | IntArray, cols: slice | IntArray) -> tuple[Arrays, Arrays]:
        return {k: v[cols] for k, v in self.arrays.items()}, {k: v[rows] for k, v in self.robots.items()}

    def evaluate(self, rules: SuitabilityRules, rows: slice | IntArray = slice(None),
                 cols: slice | IntArray = slice(None)) -> tuple[AnyFloatArray, BoolArray]:
        """(fit, passed), shape (requirements ``cols``, robots ``rows``)."""
        reqs, robots = self._slices(rows, cols)
        return self.kind.evaluate(reqs, robots, rules.curve)

    def margin(self, rows: slice | IntArray = slice(None), cols: slice | IntArray = slice(None)) -> AnyFloatArray:
        """The kind's signed normalised margin, shape (requirements ``cols``, robots ``rows``)."""
        reqs, robots = self._slices(rows, cols)
        return self.kind.margin(reqs, robots)

    def column(self, j: int) -> slice:
        """The block's column of task ``j`` (which names the attribute)."""
        col = int(np.searchsorted(self.tasks, j))
        return slice(col, col + 1)


# --------------------------------------------------------------------------- the matrix


@dataclass(frozen=True)
class Component:
    """A component of a cell the rules cannot judge (for the LLM stage)."""

    kind: str  # "requirement" | "description" | "robot_capability"
    attribute: str | None
    reason: str
    hard: bool
    weight: float
    text: str  # the words the fallback's keyword match uses

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "attribute": self.attribute, "reason": self.reason, "hard": self.hard, "weight": self.weight}


class SuitabilityMatrix:
    """Robots × tasks suitability in [0, 1] with explanations on demand.

    ``scores[i, j]`` is robot ``robots[i]`` for task ``tasks[j]``; ``feasible`` is
    ``scores > 0``; ``undetermined[i, j]`` marks cells whose components the rules cannot
    judge; ``source[i, j]`` is one of :data:`SOURCES`. Immutable: :meth:`with_llm_scores`
    returns a new matrix.
    """

    SOURCES = ("rules", "fallback", "llm", "given")

    def __init__(self, robots: Sequence[str], tasks: Sequence[str], scores: npt.ArrayLike, *,
                 undetermined: BoolArray | None = None, source: npt.NDArray[np.int8] | None = None,
                 scenario: Scenario | None = None, rules: SuitabilityRules = DEFAULT_RULES,
                 _state: dict[str, Any] | None = None):
        scores = np.array(scores, dtype=np.float64)
        if scores.shape != (len(robots), len(tasks)):
            raise ValueError(f"scores: shape {scores.shape} is not robots × tasks = ({len(robots)}, {len(tasks)})")
        if scores.size and (not np.all(np.isfinite(scores)) or scores.min() < 0 or scores.max() > 1):
            raise ValueError("scores: every score must be a finite number in [0, 1]")
        self.robots = list(robots)
        self.tasks = list(tasks)
        self.scores = scores
        self.scores.setflags(write=False)
        self.feasible = scores > 0
        self.feasible.setflags(write=False)
        shape = scores.shape
        self.undetermined = np.zeros(shape, dtype=bool) if undetermined is None else undetermined
        self.source = np.zeros(shape, dtype=np.int8) if source is None else source  # index into SOURCES
        self.scenario = scenario
        self.rules = rules
        self._s = _state or {}

    # ---- construction

    @classmethod
    def from_scores(cls, robots: Sequence[str], tasks: Sequence[str], scores: npt.ArrayLike) -> SuitabilityMatrix:
        """A matrix of given scores (source ``"given"``), e.g. for experiments on random matrices."""
        scores = np.asarray(scores, dtype=np.float64)
        source = np.full(scores.shape, cls.SOURCES.index("given"), dtype=np.int8)
        return cls(robots, tasks, scores, source=source)

    # ---- queries

    @property
    def shape(self) -> tuple[int, int]:
        return self.scores.shape

    @property
    def hard_failures(self) -> npt.NDArray[np.int16]:
        """(robots, tasks) number of hard requirements each cell fails (0 for given matrices)."""
        if "hard_failures" in self._s:
            failures: npt.NDArray[np.int16] = self._s["hard_failures"]
            return failures
        return np.where(self.feasible, 0, 1).astype(np.int16)

    def requirement_passes(self, j: int, rows: IntArray) -> dict[str, BoolArray]:
        """For task ``j``: each judged requirement's pass (bool array) over robots ``rows``."""
        out: dict[str, BoolArray] = {}
        if self.scenario is None:
            return out
        for name, req in self.scenario.requirements[j].items():
            if not kind_of(req).judged:
                continue
            block: _Block = self._s["blocks"][name]
            _, ok = block.evaluate(self.rules, rows=rows, cols=block.column(j))
            out[name] = ok[0]
        return out

    def shortfall(self, rows: Sequence[int] | IntArray, cols: Sequence[int] | IntArray) -> FloatArray:
        """How far robots ``rows`` miss tasks ``cols`` (distinct): shape (rows, cols), the sum over the
        cell's failed hard requirements of each one's normalised shortfall, ``−margin`` of its kind
        clipped to [0, 1] (1: misses wholly, e.g. not stated). 0 where no judged hard requirement
        fails, and everywhere for a matrix of given scores. With :attr:`hard_failures` it ranks how
        close a robot comes to a task (:mod:`app.engine.assignment`'s "closest")."""
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        out = np.zeros((len(cols), len(rows)))
        if self.scenario is None or not len(rows) or not len(cols):
            return out.T
        position = np.full(len(self.tasks), -1, dtype=np.int64)
        position[cols] = np.arange(len(cols))
        block: _Block
        for block in self._s["blocks"].values():
            at = np.nonzero(block.hard & (position[block.tasks] >= 0))[0]
            if not len(at):
                continue
            _, ok = block.evaluate(self.rules, rows=rows, cols=at)
            miss = np.clip(-block.margin(rows=rows, cols=at), 0.0, 1.0)
            miss[ok] = 0.0
            np.add.at(out, position[block.tasks[at]], miss)
        return out.T

    def undetermined_cells(self) -> list[tuple[int, int]]:
        """``(i, j)`` of every undetermined cell, row by row."""
        return [(int(i), int(j)) for i, j in zip(*np.nonzero(self.undetermined))]

    def components(self, i: int, j: int) -> list[Component]:
        """The components of cell ``(i, j)`` in question (empty if the rules decided it)."""
        self._check_cell(i, j)
        if not self.undetermined[i, j]:
            return []
        return list(self._s["task_components"][j]) + list(self._s["robot_components"][i])

    def cell(self, i: int, j: int) -> dict[str, Any]:
        """The explanation of cell ``(i, j)``: per requirement pass/fail, margin and fit; the source."""
        self._check_cell(i, j)
        source = self.SOURCES[int(self.source[i, j])]
        out: dict[str, Any] = {"score": round(float(self.scores[i, j]), 4), "source": source}
        if source == "given":
            return out
        sc = self.scenario
        assert sc is not None
        reqs = [self._explain(i, j, name, req) for name, req in sc.requirements[j].items() if kind_of(req).judged]
        out["requirements"] = reqs
        failed = [r for r in reqs if not r["passed"] and r["hard"]]
        if failed:
            out["reason"] = "fails " + "; ".join(r["text"] for r in failed)
        elif not sc.requirements[j] and not self.undetermined[i, j]:
            out["reason"] = "the task states no requirements: any robot can do it"
        if self.undetermined[i, j]:
            comps = self.components(i, j)
            if source == "llm":
                out.update(self._s["llm"][(i, j)])
                out["undetermined"] = [c.to_json() for c in comps]
            else:
                robot_words = robot_keywords(sc.robots[i], sc.capabilities[i])
                rows = []
                for c in comps:
                    entry = c.to_json()
                    if c.kind != "robot_capability":
                        matched = sorted(keywords(c.text) & robot_words)
                        entry["matched_keywords"] = matched
                        entry["fit"] = round(self._keyword_fit(len(matched)), 4)
                    else:
                        entry["fit"] = None
                    rows.append(entry)
                out["undetermined"] = rows
                out["rule"] = "keyword-match"
                note = self._s.get("llm_fallback", {}).get((i, j))
                if note is not None:
                    out["llm_fallback"] = dict(note)
                out["reason"] = (
                    "the rules cannot judge: " + "; ".join(c.reason for c in comps)
                    + f"; fallback without an LLM: each task component scores {self.rules.fallback_neutral:g} (neutral)"
                    f" + {self.rules.fallback_per_keyword:g} per keyword shared with the robot's profile"
                    f" (at most {self.rules.fallback_max_keywords}); undeclared robot capabilities are not scored"
                )
        return out

    def to_json(self, *, cells: bool = True, digits: int = 4) -> dict[str, Any]:
        """The plan result's ``suitability`` section (``cells`` may be left out for huge matrices)."""
        out: dict[str, Any] = {
            "robots": self.robots,
            "tasks": self.tasks,
            "scores": np.round(self.scores, digits).tolist(),
            "undetermined": [list(c) for c in self.undetermined_cells()],
        }
        if cells:
            out["cells"] = [[self.cell(i, j) for j in range(len(self.tasks))] for i in range(len(self.robots))]
        return out

    # ---- the LLM stage

    def with_llm_scores(self, answers: Mapping[tuple[int, int], tuple[float, Mapping[str, Any] | str]]) -> SuitabilityMatrix:
        """A new matrix with the LLM's answers for undetermined cells.

        ``answers[(i, j)] = (score, explanation)``: ``score`` in [0, 1] is the LLM's fit of
        the cell's components in question (not of the whole cell); the cell's score is the
        weighted mean of the rules' fits of the judged requirements and this fit for the
        components in question (weights summed), and 0 when ``score`` is 0 and one of those
        components is a hard requirement or the task's description. ``explanation`` (a
        mapping, e.g. ``{"model", "rationale", "cached"}``, or a rationale string) is kept
        in the cell with ``"source": "llm"``. Raises ValueError naming the cell if it is not
        undetermined or the score is not a number in [0, 1]; nothing changes then.
        """
        updates: dict[tuple[int, int], tuple[float, dict[str, Any]]] = {}
        for key, value in answers.items():
            if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, (int, np.integer)) for k in key)):
                raise ValueError(f"answers: key {key!r} is not a cell (i, j)")
            i, j = int(key[0]), int(key[1])
            self._check_cell(i, j)
            where = f"answers[({i}, {j})] (robot '{self.robots[i]}', task '{self.tasks[j]}')"
            if not self.undetermined[i, j]:
                raise ValueError(f"{where}: the cell is not undetermined; the rules decided it")
            if not (isinstance(value, tuple) and len(value) == 2):
                raise ValueError(f"{where}: expected (score, explanation)")
            score, explanation = value
            if (isinstance(score, bool) or not isinstance(score, (int, float, np.floating)) or not math.isfinite(score)
                    or not 0 <= score <= 1):
                raise ValueError(f"{where}: score must be a number in [0, 1], got {score!r}")
            if isinstance(explanation, str):
                explanation = {"rationale": explanation}
            elif not isinstance(explanation, Mapping):
                raise ValueError(f"{where}: explanation must be a mapping or a string")
            updates[(i, j)] = (float(score), {k: v for k, v in explanation.items() if k not in ("score", "source")})
        scores = self.scores.copy()
        source = self.source.copy()
        llm = dict(self._s.get("llm", {}))
        notes = dict(self._s.get("llm_fallback", {}))
        for (i, j), (fit, explanation) in updates.items():
            judged_sum, judged_w = self._judged(i, j)
            comps = self.components(i, j)
            w = sum(c.weight for c in comps)
            hard = any(c.hard and c.kind != "robot_capability" for c in comps)
            scores[i, j] = 0.0 if (fit == 0 and hard) else (judged_sum + w * fit) / (judged_w + w)
            source[i, j] = self.SOURCES.index("llm")
            llm[(i, j)] = {"llm_fit": fit, **explanation}
            notes.pop((i, j), None)
        state = dict(self._s)
        state["llm"] = llm
        state["llm_fallback"] = notes
        return SuitabilityMatrix(self.robots, self.tasks, scores, undetermined=self.undetermined, source=source,
                                 scenario=self.scenario, rules=self.rules, _state=state)

    def with_llm_fallbacks(self, notes: Mapping[tuple[int, int], Mapping[str, Any]]) -> SuitabilityMatrix:
        """A new matrix whose fallback cells say why the LLM did not score them.

        ``notes[(i, j)]`` (e.g. ``{"kind": "timeout", "reason": …, "value_used": 0.65}``) is
        shown as ``llm_fallback`` in the explanation of cell ``(i, j)``, which must be an
        undetermined cell still holding the fallback score (the score is unchanged). Raises
        ValueError naming the cell otherwise; the original matrix is unchanged.
        """
        merged = dict(self._s.get("llm_fallback", {}))
        fallback = self.SOURCES.index("fallback")
        for key, note in notes.items():
            if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(k, (int, np.integer)) for k in key)):
                raise ValueError(f"notes: key {key!r} is not a cell (i, j)")
            i, j = int(key[0]), int(key[1])
            self._check_cell(i, j)
            if not self.undetermined[i, j] or self.source[i, j] != fallback:
                raise ValueError(f"notes[({i}, {j})] (robot '{self.robots[i]}', task '{self.tasks[j]}'): "
                                 "the cell does not hold the fallback score")
            if not isinstance(note, Mapping):
                raise ValueError(f"notes[({i}, {j})]: must be a mapping")
            merged[(i, j)] = dict(note)
        state = dict(self._s)
        state["llm_fallback"] = merged
        return SuitabilityMatrix(self.robots, self.tasks, self.scores, undetermined=self.undetermined,
                                 source=self.source, scenario=self.scenario, rules=self.rules, _state=state)

    # ---- internals

    def _check_cell(self, i: int, j: int) -> None:
        n_r, n_t = self.shape
        if not (0 <= i < n_r and 0 <= j < n_t):
            raise ValueError(f"cell ({i}, {j}) is outside the {n_r} × {n_t} matrix")

    def _keyword_fit(self, matched: int) -> float:
        r = self.rules
        return r.fallback_neutral + r.fallback_per_keyword * min(matched, r.fallback_max_keywords)

    def _block_fit(self, i: int, j: int, name: str) -> tuple[float, bool]:
        block: _Block = self._s["blocks"][name]
        fit, ok = block.evaluate(self.rules, rows=slice(i, i + 1), cols=block.column(j))
        return float(fit[0, 0]), bool(ok[0, 0])  # (1 requirement, 1 robot)

    def _judged(self, i: int, j: int) -> tuple[float, float]:
        """Weighted sum of fits and sum of weights of the judged requirements of cell (i, j)."""
        total, weights = 0.0, 0.0
        assert self.scenario is not None
        for name, req in self.scenario.requirements[j].items():
            if not kind_of(req).judged:
                continue
            fit, ok = self._block_fit(i, j, name)
            total += req.weight * (fit if ok else self.rules.soft_miss_fit)
            weights += req.weight
        return total, weights

    def _explain(self, i: int, j: int, name: str, req: Requirement) -> dict[str, Any]:
        fit, ok = self._block_fit(i, j, name)
        assert self.scenario is not None
        value = self.scenario.capabilities[i].get(name)
        kind = kind_of(req)
        entry: dict[str, Any] = {"attribute": name, "kind": kind.name, "hard": req.hard,
                                 "weight": req.weight, "required": kind.describe(req)}
        entry.update(kind.explain(req, value))
        entry["passed"] = ok
        entry["fit"] = round(fit if ok else (0.0 if req.hard else self.rules.soft_miss_fit), 4)
        entry["text"] = f"{name} {entry['value_text']}, needs {entry['required']}"
        return entry


def describe_requirement(req: Requirement) -> str:
    """A requirement in words, as its kind says it: ``≥ 400 kg``, ``flat … uneven``, ``all of {welder}``."""
    return kind_of(req).describe(req)


# --------------------------------------------------------------------------- computing


def compute_suitability(scenario: Scenario, rules: SuitabilityRules = DEFAULT_RULES) -> SuitabilityMatrix:
    """The Suitability Matrix of every robot × every task of ``scenario`` (all statuses).

    Deterministic; vectorised per attribute (see the module docstring for the rules).
    """
    robots, tasks = scenario.robots, scenario.tasks
    n_r, n_t = len(robots), len(tasks)
    caps, task_reqs = scenario.capabilities, scenario.requirements
    vocab = scenario.vocabulary.attributes

    # gather requirements per attribute
    per_attr: dict[str, list[tuple[int, Requirement]]] = {}
    task_components: list[tuple[Component, ...]] = []
    for j, (task, reqs) in enumerate(zip(tasks, task_reqs)):
        comps: list[Component] = []
        for name, req in reqs.items():
            if not kind_of(req).judged:
                assert isinstance(req, UndeterminedRequirement), "a kind the rules do not judge keeps it undetermined"
                comps.append(Component("requirement", name, f"task '{task.name}': {req.reason}", req.hard, req.weight,
                                       f"{name} {_text_of(req.raw)}"))
            else:
                per_attr.setdefault(name, []).append((j, req))
        if not reqs and task.description.strip():
            comps.append(Component("description", None, f"task '{task.name}' is described only in words", True, 1.0,
                                   f"{task.name} {task.type} {task.description}"))
        task_components.append(tuple(comps))

    robot_components: list[tuple[Component, ...]] = []
    for robot, cap in zip(robots, caps):
        robot_components.append(tuple(
            Component("robot_capability", name, f"robot '{robot.name}': capability '{name}' is not declared", False, 1.0, name)
            for name in cap if name not in vocab
        ))

    # accumulated task-major (tasks × robots): a block adds to whole rows
    num = np.zeros((n_t, n_r))
    den = np.zeros(n_t)
    n_fail = np.zeros((n_t, n_r), dtype=np.int16)  # failed hard requirements per cell
    blocks: dict[str, _Block] = {}
    for name, entries in per_attr.items():
        kind = kind_of(entries[0][1])
        cols = np.array([j for j, _ in entries], dtype=np.int64)
        judged = [r for _, r in entries]
        hard = np.array([r.hard for r in judged], dtype=np.bool_)
        weight = np.array([r.weight for r in judged], dtype=np.float64)
        arrays, robot_arrays = kind.arrays(judged, [c.get(name) for c in caps])
        block = blocks[name] = _Block(name, kind, cols, judged, hard, weight, arrays, robot_arrays)
        fit, ok = block.evaluate(rules)
        den[cols] += weight
        if hard.all():  # a failed hard requirement zeroes the cell anyway: its fit need not be replaced
            fit *= weight[:, None]
            num[cols] += fit
            n_fail[cols] += ~ok
            continue
        fit[~ok & ~hard[:, None]] = rules.soft_miss_fit
        fit *= weight[:, None]
        num[cols] += fit
        if hard.any():
            n_fail[cols[hard]] += ~ok[hard]

    # undetermined components: keyword fallback, vectorised over (robot, component)
    comp_task = [(j, c) for j, comps in enumerate(task_components) for c in comps]
    if comp_task:
        vocab_words: dict[str, int] = {}
        comp_words = [keywords(c.text) for _, c in comp_task]
        for ws in comp_words:
            for w in ws:
                vocab_words.setdefault(w, len(vocab_words))
        V = max(len(vocab_words), 1)
        r_rows, r_cols = [], []
        for i, ws in enumerate(robot_keywords(r, c) for r, c in zip(robots, caps)):
            idx = [vocab_words[w] for w in ws if w in vocab_words]
            r_rows += [i] * len(idx)
            r_cols += idx
        c_rows, c_cols = [], []
        for k, ws in enumerate(comp_words):
            c_rows += [k] * len(ws)
            c_cols += [vocab_words[w] for w in ws]
        R = csr_matrix((np.ones(len(r_rows), dtype=np.int32), (r_rows, r_cols)), shape=(n_r, V))
        C = csr_matrix((np.ones(len(c_rows), dtype=np.int32), (c_rows, c_cols)), shape=(len(comp_task), V))
        # shared keywords per (robot, component); sparse, no BLAS threads
        matched = (R @ C.T).toarray()  # type: ignore[union-attr]  # sparse @ sparse is sparse (scipy-stubs: or dense)
        kw_fit = rules.fallback_neutral + rules.fallback_per_keyword * np.minimum(matched, rules.fallback_max_keywords)
        comp_cols = np.array([j for j, _ in comp_task], dtype=np.int64)
        comp_w = np.array([c.weight for _, c in comp_task])
        np.add.at(num, comp_cols, (kw_fit * comp_w[None, :]).T)
        np.add.at(den, comp_cols, comp_w)

    hard_fail = n_fail > 0
    task_undet = np.array([bool(c) for c in task_components], dtype=bool)
    robot_undet = np.array([bool(c) for c in robot_components], dtype=bool)
    num /= np.where(den > 0, den, 1.0)[:, None]
    num[den == 0] = rules.no_requirements_score
    np.clip(num, 0.0, 1.0, out=num)
    num[hard_fail] = 0.0
    scores = np.ascontiguousarray(num.T)
    hard_fail = hard_fail.T
    hard_failures = np.ascontiguousarray(n_fail.T)
    undetermined = ~hard_fail & (task_undet[None, :] | robot_undet[:, None])
    source = np.where(undetermined, SuitabilityMatrix.SOURCES.index("fallback"), 0).astype(np.int8)
    state = {"blocks": blocks, "task_components": task_components,
             "robot_components": robot_components, "hard_failures": hard_failures, "llm": {}}
    return SuitabilityMatrix([r.name for r in robots], [t.name for t in tasks], scores, undetermined=undetermined,
                             source=source, scenario=scenario, rules=rules, _state=state)
