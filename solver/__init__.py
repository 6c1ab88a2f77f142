"""wfw's guaranteed verifier: is a prescribed box of poses of a cable-driven parallel robot fully
inside its wrench-feasible workspace, for every geometry within tolerance? With a proof.

Public API (users import from here, never from ``solver._core``)::

    from solver import Problem, verify, point_check, interval_wrench_matrix, examples
    problem = Problem.load("examples/planar-hp-0.1.yaml")
    result = verify(problem, eps=0.01)        # result.verdict in {"true", "false", "unknown"}
    wfw = map_workspace(problem, eps=0.01)    # boxes inside, outside, undecided (Fig. 4)
    solver.plot(wfw, problem, "map.png")      # a picture
"""

from solver import examples
from solver.api import failing_wrenches, interval_wrench_matrix, load_result, point_check, verify
from solver.clearance import clearance_check
from solver.clearance_results import ClearanceCheckResult, ClearanceDistance, ClearanceSummary, ClearanceWitness
from solver.errors import OptionError, ProblemError, WfwError
from solver.maps import load_map, map_workspace, total_orientation
from solver.problem import Problem
from solver.results import (
    Box,
    Boxes,
    MapResult,
    PointCheckResult,
    Progress,
    Stats,
    TensionResult,
    VerifyResult,
    VertexCheck,
    Volumes,
    Witness,
    WrenchMatrixResult,
)
from solver.tension import tension_distribution

__all__ = [
    "Box",
    "Boxes",
    "ClearanceCheckResult",
    "ClearanceDistance",
    "ClearanceSummary",
    "ClearanceWitness",
    "MapResult",
    "OptionError",
    "PointCheckResult",
    "Problem",
    "ProblemError",
    "Progress",
    "Stats",
    "TensionResult",
    "VerifyResult",
    "VertexCheck",
    "Volumes",
    "WfwError",
    "Witness",
    "WrenchMatrixResult",
    "clearance_check",
    "examples",
    "failing_wrenches",
    "interval_wrench_matrix",
    "load_map",
    "load_result",
    "map_workspace",
    "plot",
    "point_check",
    "tension_distribution",
    "total_orientation",
    "verify",
]


def __getattr__(name: str):
    if name == "plot":  # the module solver.plot, callable: solver.plot(result, problem, path=...)
        import importlib

        return importlib.import_module("solver.plot")  # matplotlib is imported on first use only
    raise AttributeError(f"module 'solver' has no attribute {name!r}")
