"""wfw's guaranteed verifier: is a prescribed box of poses of a cable-driven parallel robot fully
inside its wrench-feasible workspace, for every geometry within tolerance? With a proof.

Public API (users import from here, never from ``solver._core``)::

    from solver import Problem, verify, point_check, interval_wrench_matrix, examples
    problem = Problem.load("examples/planar-hp-0.1.yaml")
    result = verify(problem, eps=0.01)        # result.verdict in {"true", "false", "unknown"}
"""

from solver import examples
from solver.api import interval_wrench_matrix, load_result, point_check, verify
from solver.errors import OptionError, ProblemError, WfwError
from solver.problem import Problem
from solver.results import (
    Box,
    PointCheckResult,
    Progress,
    Stats,
    VerifyResult,
    VertexCheck,
    Witness,
    WrenchMatrixResult,
)

__all__ = [
    "Box",
    "OptionError",
    "PointCheckResult",
    "Problem",
    "ProblemError",
    "Progress",
    "Stats",
    "VerifyResult",
    "VertexCheck",
    "WfwError",
    "Witness",
    "WrenchMatrixResult",
    "examples",
    "interval_wrench_matrix",
    "load_result",
    "point_check",
    "verify",
]
