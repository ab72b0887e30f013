"""Multi-agent path finding on grids: optimal CBS and bounded-suboptimal ECBS.

Public interface::

    from app.engine.mapf import solve, load_instance, validate_paths
    inst = load_instance("map.yaml")                    # or load_instance("x.map", scen="x.scen", agents=20)
    result = solve(inst.grid, inst.starts, inst.goals, algo="cbs", time_limit_s=30, names=inst.names)
    result.status, result.sum_of_costs, result.paths    # "optimal", 1144, [[(x, y), ...], ...]
    validate_paths(inst.grid, inst.starts, inst.goals, result.paths).ok

The names below are imported on first use, so ``import app.engine.mapf.formats`` (which
the scenario schema does) stays light. See ``docs/mapf.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CBS": "cbs", "CbsOptions": "cbs", "ECBS": "ecbs",
    "Environment": "environment", "GraphEnvironment": "environment", "GridEnvironment": "environment",
    "FormatError": "formats", "parse_movingai_map": "formats", "Grid": "grid",
    "MapfInputError": "instance", "MapfInstance": "instance", "check_agents": "instance", "load_instance": "instance",
    "MapfResult": "result", "STATUSES": "result", "MapfProblem": "solver", "prepare": "solver", "solve": "solver",
    "Validation": "validate", "validate_paths": "validate",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'app.engine.mapf' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
