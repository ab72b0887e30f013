"""Capability kinds: the registry, each kind's margin worked by hand, margins agreeing with passes,
the dashboard's forms, and a new kind added in two files."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from app.bench.assign import synthetic_scenario
from app.engine.capabilities import KINDS, AttributeSpec, CapabilityKind, kind_of, register
from app.engine.capabilities.base import AttributeBase, Requirement
from app.engine.capabilities.number import NumberAttribute
from app.engine.profiles import Vocabulary, load_scenario
from app.engine.suitability import DEFAULT_RULES, compute_suitability

ROOT = Path(__file__).resolve().parents[2]
METHODS = ("capability", "parse", "arrays", "evaluate", "margin", "describe", "explain", "best", "hint", "form")


def test_the_registry_holds_every_kind_once_with_its_declaration_and_requirement():
    assert set(KINDS) == {"number", "ordinal", "set", "boolean", "text"}
    vocab = Vocabulary.from_declared()
    samples = {"number": ("payload_kg", 400), "ordinal": ("terrain", "flat"), "set": ("tools", ["welder"]),
               "boolean": ("anchoring", True), "text": ("notes", "only at night")}
    for name, kind in KINDS.items():
        assert kind.attribute.model_fields["kind"].default == name
        attribute, raw = samples[name]
        req = vocab.requirement(attribute, raw)
        assert type(req) is kind.requirement_type and kind_of(req) is kind
        params = {"levels": ["a", "b"]} if name == "ordinal" else {}
        declared = TypeAdapter(AttributeSpec).validate_python({"kind": name, **params})
        assert type(declared) is kind.attribute
    for kind in KINDS.values():  # a judged kind implements every method; the text kind parses and describes only
        missing = [m for m in METHODS if getattr(type(kind), m) is getattr(CapabilityKind, m)]
        expected = [] if kind.judged else ["parse", "arrays", "evaluate", "margin"]
        assert missing == expected, (kind.name, missing)
    with pytest.raises(ValidationError, match="does not match any of the expected tags"):
        TypeAdapter(AttributeSpec).validate_python({"kind": "colour"})


def test_register_refuses_a_kind_whose_declaration_disagrees_or_that_exists():
    class Odd(AttributeBase):
        kind: Literal["odd"] = "odd"

    class Mismatch(CapabilityKind[Any, Any]):
        name = "even"
        attribute = Odd
        requirement_type = Requirement

    with pytest.raises(TypeError, match="'odd' is not the kind's name 'even'"):
        register(Mismatch)

    class Again(CapabilityKind[Any, Any]):
        name = "number"
        attribute = NumberAttribute
        requirement_type = Requirement

    with pytest.raises(TypeError, match="registered twice"):
        register(Again)
    assert type(KINDS["number"]).__name__ == "NumberKind"


def margins(requirement: dict[str, Any], capabilities: list[dict[str, Any]]) -> list[float]:
    """The margin of one requirement (on attribute ``name``) for each robot's capabilities."""
    [(name, raw)] = requirement.items()
    doc = {"site": {"name": "s", "width": 10, "height": 2},
           "robots": [{"name": f"R{i}", "start": [i, 0], "capabilities": c} for i, c in enumerate(capabilities)],
           "tasks": [{"name": "T", "location": [0, 1], "requirements": {name: raw}}]}
    sc = load_scenario(doc)
    req = sc.requirements[0][name]
    kind = kind_of(req)
    reqs, robots = kind.arrays([req], [c.get(name) for c in sc.capabilities])
    return [round(float(m), 4) for m in kind.margin(reqs, robots)[0]]


def test_margins_worked_by_hand():
    # number, min 12 m/s: 11.5 misses by 0.5 / 12; 24 is 100 % headroom; not stated misses wholly; 0 is −1
    wind = [{"max_wind_m_s": 11.5}, {"max_wind_m_s": 24}, {}, {"max_wind_m_s": 0}, {"max_wind_m_s": 12}]
    assert margins({"max_wind_m_s": {"min": 12}}, wind) == [-0.0417, 1.0, -1.0, -1.0, 0.0]
    # number, max 2 mm: 3 mm is 50 % over; 10 mm is clipped at −1; a range takes the tighter side
    assert margins({"precision_mm": {"max": 2}}, [{"precision_mm": 3}, {"precision_mm": 10}, {"precision_mm": 1}]) == [-0.5, -1.0, 0.5]
    loads = [{"payload_kg": 150}, {"payload_kg": 250}, {"payload_kg": "0.09 t"}]
    assert margins({"payload_kg": {"min": 100, "max": 200}}, loads) == [0.25, -0.25, -0.1]
    # ordinal on fixed < flat < uneven < rough (3 steps): one level short is −1/3
    terrain = [{"terrain": "flat"}, {"terrain": "rough"}, {}, {"terrain": "fixed"}]
    assert margins({"terrain": {"min": "uneven"}}, terrain) == [-0.3333, 0.3333, -1.0, -0.6667]
    assert margins({"terrain": {"equals": "flat"}}, terrain) == [0.0, -0.6667, -1.0, -0.3333]
    # set: the share of what is asked that is missed
    tools = [{"tools": ["welder"]}, {"tools": ["welder", "torch"]}, {}, {"tools": ["gripper", "welder", "bolt_driver"]}]
    asked = {"tools": {"all_of": ["welder", "gripper"], "any_of": ["bolt_driver", "hook"], "none_of": ["torch"]}}
    assert margins(asked, tools) == [-0.5, -0.75, -0.75, 0.0]
    # boolean
    assert margins({"anchoring": True}, [{"anchoring": True}, {"anchoring": False}, {}]) == [0.0, -1.0, -1.0]


def test_margins_agree_with_passes_on_a_synthetic_site():
    sc = load_scenario(synthetic_scenario(30, 40, requirements=8, seed=11))
    m = compute_suitability(sc)
    checked = 0
    for block in m._s["blocks"].values():
        _, ok = block.evaluate(DEFAULT_RULES)
        margin = block.margin()
        assert margin.shape == ok.shape and np.all(margin >= -1.0)
        assert np.array_equal(ok, margin >= -1e-6), block.attribute
        checked += ok.size
    assert checked > 1000


def test_hints_and_forms_come_from_the_kinds():
    vocab = Vocabulary.from_declared({"lift_t": NumberAttribute(unit="t", min=0, max=40), "count": NumberAttribute()})
    kind = KINDS["number"]
    assert kind.hint(vocab.attributes["payload_kg"]) == "number, in kg, ≥ 0"
    assert kind.hint(vocab.attributes["lift_t"]) == "number, in t, 0 … 40"
    assert kind.hint(vocab.attributes["count"]) == "number"
    assert vocab.attributes["reach_m"].unit == "m"
    form = kind.form(vocab.attributes["payload_kg"])
    assert form.bare_key == "min" and form.value.label == "Value (kg)" and form.value.input == "quantity"
    assert [(c.key, c.label) for c in form.requirement] == [("min", "At least (kg)"), ("max", "At most (kg)")]
    terrain = KINDS["ordinal"].form(vocab.attributes["terrain"])
    assert [c.key for c in terrain.requirement] == ["min", "max", "equals"]
    assert terrain.value.options == ["fixed", "flat", "uneven", "rough"]
    assert [c.label for c in KINDS["set"].form(vocab.attributes["tools"]).requirement] == ["All of", "Any of", "None of"]
    text = KINDS["text"].form(vocab.attributes["notes"])
    assert not text.judged and text.bare_key is None and [c.key for c in text.requirement] == [None]


CHOICE_KIND = '''
"""The ``choice`` kind: one of the declared values, unordered (a crane's hook type)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .base import Arrays, AttributeBase, CapabilityKind, Curve, KindForm, Requirement, names, register, widget


class ChoiceAttribute(AttributeBase):
    kind: Literal["choice"] = "choice"
    values: list[str]


@dataclass(frozen=True)
class ChoiceRequirement(Requirement):
    attribute: str
    any_of: frozenset[str]
    hard: bool = True
    weight: float = 1.0


@register
class ChoiceKind(CapabilityKind[ChoiceAttribute, ChoiceRequirement]):
    name = "choice"
    attribute = ChoiceAttribute
    requirement_type = ChoiceRequirement
    requirement_keys = ("any_of",)
    bare_key = "any_of"

    def info(self, spec):
        return {"values": list(spec.values)}

    def hint(self, spec):
        return "one of " + ", ".join(spec.values)

    def form(self, spec):
        return KindForm(judged=True, bare_key="any_of", value=widget(None, "Choice", "level", options=spec.values),
                        requirement=[widget("any_of", "Any of", "names")])

    def capability(self, spec, value):
        [choice] = names(value, "a choice")
        if choice not in spec.values:
            raise ValueError(f"{choice!r} is not one of {spec.values}")
        return choice

    def parse(self, name, spec, body, hard, weight):
        return ChoiceRequirement(name, names(body["any_of"], "any_of"), hard, weight)

    def arrays(self, reqs, values):
        return ({"any_of": np.array([sorted(r.any_of) for r in reqs], dtype=object)},
                {"value": np.array(list(values), dtype=object)})

    def evaluate(self, reqs, robots, curve):
        ok = np.array([[v in set(a) for v in robots["value"]] for a in reqs["any_of"]], dtype=bool).reshape(len(reqs["any_of"]), -1)
        return ok.astype(np.float32), ok

    def margin(self, reqs, robots):
        return np.where(self.evaluate(reqs, robots, None)[1], 0.0, -1.0)

    def describe(self, req):
        return "one of {" + ", ".join(sorted(req.any_of)) + "}"

    def explain(self, req, value):
        return {"value": value, "value_text": value or "(not stated)", "margin": 0 if value in req.any_of else -1}

    def best(self, req, values):
        return "no robot has " + " or ".join(sorted(req.any_of))
'''

PROBE = '''
import json
from app.engine.assignment import assign
from pydantic import ValidationError
from app.engine.profiles import format_errors, load_scenario
from app.engine.suitability import compute_suitability
from app.models import AttributeInfo

doc = {"site": {"name": "s", "width": 6, "height": 2},
       "attributes": {"hook": {"kind": "choice", "values": ["single", "twin", "vacuum"]}},
       "robots": [{"name": "A", "start": [0, 0], "capabilities": {"hook": "twin"}},
                  {"name": "B", "start": [1, 0], "capabilities": {"hook": "single"}}],
       "tasks": [{"name": "glass", "location": [5, 1], "requirements": {"hook": ["vacuum"]}},
                 {"name": "beam", "location": [4, 1], "requirements": {"hook": {"any_of": ["twin"]}}}]}
sc = load_scenario(doc)
m = compute_suitability(sc)
res = assign(sc, m)
try:
    load_scenario({**doc, "robots": [{"name": "C", "start": [0, 0], "capabilities": {"hook": "magnet"}}]})
    refused = None
except ValidationError as exc:
    refused = format_errors(exc)
info = AttributeInfo.of("hook", sc.vocabulary.attributes["hook"], declared=True)
print(json.dumps({"scores": m.scores.tolist(), "cell": m.cell(1, 1), "assignment": res.assignment,
                  "tasks": res.unassigned_tasks, "refused": refused, "hint": info.hint, "values": info.values}))
'''


@pytest.mark.slow
def test_a_new_kind_is_one_module_and_one_import(tmp_path):
    """The steps of docs/architecture.md ("Adding a capability kind") on a copy of the package."""
    app = tmp_path / "app"
    shutil.copytree(ROOT / "app", app, ignore=shutil.ignore_patterns("__pycache__"))
    kinds = app / "engine" / "capabilities"
    (kinds / "choice.py").write_text(CHOICE_KIND.lstrip())  # file 1: the kind
    init = kinds / "__init__.py"  # file 2: its import
    text = init.read_text()
    assert "from . import boolean, number, ordinal, sets, text\n" in text
    init.write_text(text.replace("from . import boolean, number, ordinal, sets, text\n",
                                 "from . import boolean, choice, number, ordinal, sets, text\n"))
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(PROBE)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    import json

    got = json.loads(out.stdout)
    assert got["scores"] == [[0.0, 1.0], [0.0, 0.0]]
    assert got["cell"]["requirements"][0]["kind"] == "choice" and got["cell"]["reason"] == "fails hook single, needs one of {twin}"
    assert got["assignment"] == {"A": ["beam"]}
    assert got["tasks"] == [{"task": "glass", "reason": "needs hook one of {vacuum}; no robot has vacuum"}]
    [refused] = got["refused"]
    assert refused["field"] == "robots[0].capabilities.hook" and "'magnet' is not one of" in refused["message"]
    assert got["hint"] == "one of single, twin, vacuum" and got["values"] == ["single", "twin", "vacuum"]
