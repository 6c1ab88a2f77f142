"""Private compiled core of wfw (Rust, PyO3). Users import :mod:`solver`, never this module.

Every function takes the plain dict of ``Problem.core_args()``: ``kind``, ``anchors`` and
``attachments`` (m lists of 3 floats, padded), ``tol_anchor``, ``tol_attach`` (half-widths),
``tau_min``, ``tau_max`` (m floats), ``f_min``, ``f_max``, ``ws_min``, ``ws_max`` (n floats).
The GIL is released while the core computes.
"""

from collections.abc import Callable, Sequence
from typing import Any

__version__: str
#: The most cables the core holds (its fixed arrays); solver.problem refuses more at load.
MAX_CABLES: int
#: A box test's share of ``pave``'s ``max_work``, in LPs.
BOX_WORK: int

def wrench_matrix(
    problem: dict[str, Any], box_min: Sequence[float], box_max: Sequence[float], denominators: bool = True
) -> dict[str, Any]:
    """Interval enclosure of W (``denominators=True``) or W* = W diag(rho) over a pose box and the
    tolerance box: ``lower``, ``upper`` (n x m lists), ``length_min``, ``length_max`` (m)."""

def point_matrix(problem: dict[str, Any], pose: Sequence[float]) -> dict[str, Any]:
    """Float wrench matrix ``w`` (n x m) and cable ``lengths`` at one pose, nominal geometry."""

def point_check(problem: dict[str, Any], pose: Sequence[float]) -> dict[str, Any]:
    """Exact point test: ``feasible``, ``lengths`` and ``vertices`` [{``wrench``, ``feasible``,
    ``tensions``}] for every distinct vertex of the wrench box."""

def pave(
    problem: dict[str, Any],
    eps: Sequence[float],
    mode: str = "verify",
    start: Sequence[tuple[Sequence[float], Sequence[float]]] | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int = 0,
    bisection: str = "largest",
    one_shot: bool = True,
    check_corners: bool = True,
    progress: Callable[[dict[str, Any]], bool] | None = None,
    flip_rohn_for_testing: bool = False,
    pending: dict[str, Any] | None = None,
    keep_pending: bool = False,
    geometry_splits: int | None = None,
    batch: int | None = None,
    max_work: int | None = None,
) -> dict[str, Any]:
    """Branch and prune over the workspace (or ``start`` boxes) at resolution ``eps`` (one value
    per pose coordinate). ``mode``: ``"verify"`` (the paper's Fig. 5: stops at the first box proven
    outside and returns it as ``witness``), ``"map"`` (Fig. 4) or ``"orient"`` (Fig. 6, total
    orientation). ``progress(dict)`` is called between batches with the GIL held; returning True
    stops the run (status ``"cancelled"``). Returns ``status``, ``inside``, ``outside``,
    ``undecided`` (numpy arrays of shape (k, 2, n): box i is ``[min, max]``), ``witness`` (dict or None), ``boxes``, ``lps``,
    ``bisections``, ``n_inside``, ``n_outside``, ``seconds``, ``threads`` and the volumes.
    ``flip_rohn_for_testing`` deliberately breaks the inside test (mirrored Rohn convention): it
    exists only so that the soundness tests can show they catch an unsound test.
    ``geometry_splits``: in verification with tolerances, the tolerance box may be halved this many
    times per pose box undecided at the resolution (None: the core's default, 0: never); the
    result's ``geometry_splits`` counts the halvings per parameter (``"anchors[3].z"``) and
    ``geometry_proven`` the pose boxes they proved inside.
    ``batch``: boxes per round instead of the core's default (128; 512 in ``"orient"`` mode); the
    budget, time limit and ``progress`` are checked between rounds. No box's outcome depends on it,
    only which box a ``"verify"`` run names as witness (the first of its round).
    ``max_work``: a budget kept like ``max_boxes`` (status ``"box_limit"``), of the core's units of
    work: ``lps`` plus ``BOX_WORK`` per box test, which track CPU time where box tests do not (a
    box test's LPs number from none to dozens). In ``"orient"`` mode it is also checked within a
    position box's orientation search, before each part test (each box of a round gets an equal
    share of what is left): a search that uses up its share stops there, its box pending with the
    parts still to prove, so a run ends within a part test per box of its last round of its budget.

    ``keep_pending``: the boxes still pending when the run stopped are not counted undecided but
    returned as ``pending``, a state of plain numpy arrays: ``boxes`` (k, 2, n), ``hints`` (k, 30:
    what each box's parent handed it), ``offsets`` (k + 1) into ``part_boxes`` (P, 2, n) and
    ``part_hints`` (P, 30), the orientation parts each box's parent left unresolved, and
    ``searching`` (k: 1.0 for a box whose orientation search ``max_work`` or the time limit
    stopped midway; its parts are then its own still to prove, and its hint its first part
    test's; a state without it has none such). Passed back as ``pending`` (instead of
    ``start``), a run continues exactly as if never stopped: slices of
    a state run anywhere give the boxes of one run together (solver/distributed.py)."""
