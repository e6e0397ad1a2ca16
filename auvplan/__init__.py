"""auvplan: time-optimal trajectories for autonomous underwater vehicles.

The pipeline, one subpackage a stage:

- :mod:`auvplan.config`: vehicle and mission files in (declared settings, the YAML
  boundary, one-line errors);
- :mod:`auvplan.model`: Fossen's 6-DOF model, the :class:`Problem` of a mission, its
  legs, the reachability and stability checks;
- :mod:`auvplan.numerics`: compiled kernels, DOP853, re-flights, worker processes;
- :mod:`auvplan.solvers`: Ipopt;
- :mod:`auvplan.methods`: the NLP and STPP_p, behind one contract
  (:class:`auvplan.methods.base.Method`), and their results;
- :mod:`auvplan.analysis`: verification, Pontryagin checks, tracking, Monte-Carlo
  flights (they return data);
- :mod:`auvplan.outputs`: HDF5 files, schedules, figures;
- :mod:`auvplan.batch`: sweeps and Pareto fronts that write a file per case.

The names below are the public API (imported on first use, so that ``import auvplan``
stays cheap)::

    import auvplan
    mission = auvplan.load_mission("configs/paper_mission.yaml")
    nlp = auvplan.solve_nlp(mission)
    plan = auvplan.solve_stpp(mission, nlp=nlp)
    auvplan.write_result("plan.h5", plan)
"""
from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("auvplan")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

#: Public name -> the module that defines it.
_API = {
    "load_mission": "auvplan.config.loader",
    "load_vehicle": "auvplan.config.loader",
    "with_overrides": "auvplan.config.loader",
    "Mission": "auvplan.config.loader",
    "NlpSettings": "auvplan.config.loader",
    "StppSettings": "auvplan.config.loader",
    "ConfigError": "auvplan.config.errors",
    "Problem": "auvplan.model.problem",
    "VehicleModel": "auvplan.model.vehicle",
    "Method": "auvplan.methods.base",
    "NlpMethod": "auvplan.methods.nlp.method",
    "StppMethod": "auvplan.methods.stpp.method",
    "solve_nlp": "auvplan.methods.nlp.method",
    "solve_stpp": "auvplan.methods.stpp.method",
    "solve_series": "auvplan.methods.stpp.method",
    "Result": "auvplan.methods.result",
    "NlpResult": "auvplan.methods.result",
    "StppResult": "auvplan.methods.result",
    "verify": "auvplan.analysis.verify",
    "lqr": "auvplan.analysis.tracking",
    "fly": "auvplan.analysis.montecarlo",
    "Perturbation": "auvplan.analysis.montecarlo",
    "read_result": "auvplan.outputs.hdf5",
    "write_result": "auvplan.outputs.hdf5",
    "plot_results": "auvplan.outputs.plots",
    "run_sweep": "auvplan.batch.sweep",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    """The public API, imported from its module on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'auvplan' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))


if TYPE_CHECKING:  # the names for type checkers and editors
    from auvplan.analysis.montecarlo import Perturbation, fly
    from auvplan.analysis.tracking import lqr
    from auvplan.analysis.verify import verify
    from auvplan.batch.sweep import run_sweep
    from auvplan.config.errors import ConfigError
    from auvplan.config.loader import (
        Mission,
        NlpSettings,
        StppSettings,
        load_mission,
        load_vehicle,
        with_overrides,
    )
    from auvplan.methods.base import Method
    from auvplan.methods.nlp.method import NlpMethod, solve_nlp
    from auvplan.methods.result import NlpResult, Result, StppResult
    from auvplan.methods.stpp.method import StppMethod, solve_series, solve_stpp
    from auvplan.model.problem import Problem
    from auvplan.model.vehicle import VehicleModel
    from auvplan.outputs.hdf5 import read_result, write_result
    from auvplan.outputs.plots import plot_results
