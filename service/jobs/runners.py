"""Runners: one entry per job kind, mapping the kind to the solver (or synthesis) function it calls.

A runner has two halves. ``prepare(input, options)`` runs in the API process: it validates the
problem (or spec, with synthesis's own model), and the options against it, and returns the document
to store, or raises :class:`InputError` naming the fields. ``run`` runs in
a worker: it calls the function with the stored document and options, the ``progress`` and
``cancel`` hooks, and returns an :class:`Outcome` (the result as JSON data, its boxes as arrays).

A kind whose function is not importable (not written yet, or not in this build) is *unavailable*:
the API answers 422 with the reason instead of queuing a job that can only fail. Plugins named in
``WFW_RUNNER_PLUGINS`` (modules with a ``register_runners()`` function calling :func:`register`)
may add runners or replace one (the tests do).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
import dataclasses
from dataclasses import dataclass
from typing import Any


class InputError(ValueError):
    """Bad input found by a runner's ``prepare``: ``errors`` is ``[{"loc": "problem.robot", "msg": ...}]``."""

    def __init__(self, errors: list[dict[str, str]]):
        super().__init__("; ".join(f"{e['loc']}: {e['msg']}" for e in errors))
        self.errors = errors


@dataclass(frozen=True)
class Hooks:
    """What a running job may call: ``progress(report)`` between batches, ``cancel()`` to poll.
    For sliced runs (``service.jobs.checkpoint``): ``slice_boxes`` (0: not sliced), the
    ``checkpoint`` to start from, and ``save_checkpoint(checkpoint)`` after each slice."""

    progress: Callable[[Mapping[str, Any]], None]
    cancel: Callable[[], bool]
    slice_boxes: int = 0
    checkpoint: Any = None
    save_checkpoint: Callable[[Any], None] | None = None


@dataclass(frozen=True)
class Outcome:
    """What a run returns: ``result``, its JSON document (for results with boxes, the summary:
    box lists empty); ``arrays``, the box arrays (``{field}_min``, ``{field}_max``) that go to the
    result store; ``boxes``, the number of boxes per box field."""

    result: dict[str, Any]
    cancelled: bool = False
    arrays: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    boxes: Mapping[str, int] = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, result: Any, cancelled: bool = False) -> Outcome:
        """From a solver result: its box fields become arrays (``service.jobs.results.split``);
        no box is turned into a Python object."""
        from service.jobs.results import split

        summary, arrays, boxes = split(result)
        return cls(summary, cancelled=cancelled, arrays=arrays, boxes=boxes)


Prepare = Callable[[Any, dict[str, Any]], dict[str, Any]]
Run = Callable[[dict[str, Any], dict[str, Any], Hooks], Outcome]


@dataclass(frozen=True)
class Runner:
    kind: str
    entry: str  # "module:function" that must be importable for the kind to be available
    prepare: Prepare
    run: Run

    def unavailable_reason(self) -> str | None:
        module, _, attr = self.entry.partition(":")
        try:
            mod = importlib.import_module(module)
        except Exception as exc:  # noqa: BLE001 - any import failure makes the kind unavailable
            return f"kind {self.kind!r} is not available on this server: cannot import {module} ({exc})"
        if not callable(getattr(mod, attr, None)):
            return f"kind {self.kind!r} is not available on this server: {module}.{attr} does not exist yet"
        return None


def _function(entry: str) -> Callable[..., Any]:
    module, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module), attr)


# --- problems ---------------------------------------------------------------------------------
def _join(prefix: str, loc: str) -> str:
    if not loc:
        return prefix
    return f"{prefix}{loc}" if loc.startswith("[") else f"{prefix}.{loc}"


def load_problem(data: Any, field: str = "problem") -> Any:
    """A validated ``solver.Problem``; :class:`InputError` with locs under ``field`` otherwise."""
    from solver.errors import ProblemError
    from solver.problem import Problem

    try:
        return Problem.from_dict(data)
    except ProblemError as exc:
        raise InputError([{"loc": _join(field, e["loc"]), "msg": e["msg"]} for e in exc.errors]) from None


def prepare_problem(data: Any, options: dict[str, Any]) -> dict[str, Any]:
    return load_problem(data).to_dict()


def prepare_point(data: Any, options: dict[str, Any]) -> dict[str, Any]:
    problem = load_problem(data)
    if len(options["pose"]) != problem.n:
        names = ", ".join(problem.pose_names)
        msg = f"expected {problem.n} values ({names}) for kind {problem.kind}"
        raise InputError([{"loc": "options.pose", "msg": msg}])
    return problem.to_dict()


def load_spec(data: Any, field: str = "spec") -> Any:
    """A validated ``synthesis.Spec`` (synthesis's own model, Ipopt options included);
    :class:`InputError` with locs under ``field`` otherwise."""
    from solver.errors import ProblemError
    from synthesis.spec import Spec

    try:
        return Spec.from_dict(data)
    except ProblemError as exc:
        raise InputError([{"loc": _join(field, e["loc"]), "msg": e["msg"]} for e in exc.errors]) from None


def prepare_spec(data: Any, options: dict[str, Any]) -> dict[str, Any]:
    """The specification as written (defaults left out), validated. The job's options and the
    server's limits are applied to it afterwards (``service.api.limits.limit_synthesis``)."""
    return load_spec(data).model_dump(mode="json", exclude_unset=True)


def _as_json(value: Any) -> Any:
    dump = getattr(value, "model_dump", None)
    return dump(mode="json") if dump is not None else value


def _was_cancelled(result: Any) -> bool:
    stats = getattr(result, "stats", None)
    return getattr(stats, "status", None) == "cancelled"


# --- runs -------------------------------------------------------------------------------------
def budgeted(entry: str, loader: Callable[[dict[str, Any]], Any] = load_problem, sliced: str | None = None) -> Run:
    """A run that calls ``function(problem, **options, progress=..., cancel=...)``: the shape of
    ``solver.verify``, ``solver.map_workspace`` and ``solver.total_orientation``. ``sliced`` (a
    kind of ``service.jobs.checkpoint.SLICED_KINDS``): the function also takes ``pending``, and
    runs in checkpointed slices when the hooks ask for them."""

    def run(doc: dict[str, Any], options: dict[str, Any], hooks: Hooks) -> Outcome:
        function = _function(entry)
        options = {**options, **_engine(entry)}
        progress = lambda p: hooks.progress(_as_json(p))  # noqa: E731
        problem = loader(doc)
        from service.jobs.checkpoint import run_sliced, sliceable

        if sliced is not None and hooks.slice_boxes > 0 and sliceable(sliced, problem, options):
            result = run_sliced(
                sliced,
                function,
                problem,
                options,
                slice_boxes=hooks.slice_boxes,
                progress=progress,
                cancel=hooks.cancel,
                start=hooks.checkpoint,
                save=hooks.save_checkpoint,
            )
        else:
            result = function(problem, **options, progress=progress, cancel=hooks.cancel)
        return Outcome.of(result, cancelled=_was_cancelled(result))

    return run


def _engine(entry: str) -> dict[str, Any]:
    """The worker's engine (``WFW_ENGINE``, ``WFW_RAY_ADDRESS``) for the solver's runs: a job spread
    over a Ray cluster gives the result the worker's own cores would (docs/distributed.md)."""
    if not entry.startswith("solver"):
        return {}
    from service.settings import get_settings

    s = get_settings()
    return {} if s.engine == "local" else {"engine": s.engine, "ray_address": s.ray_address}


def run_synthesis(doc: dict[str, Any], options: dict[str, Any], hooks: Hooks) -> Outcome:
    """``synthesis.synthesize(spec)``: every budget is in the stored spec (the job's options were
    written into it, within the server's limits, when the job was submitted)."""
    result = _function("synthesis.loop:synthesize")(
        load_spec(doc), progress=lambda p: hooks.progress(_as_json(p)), cancel=hooks.cancel
    )
    return Outcome(_as_json(result), cancelled=getattr(result, "status", None) == "cancelled")


def run_point_check(doc: dict[str, Any], options: dict[str, Any], hooks: Hooks) -> Outcome:
    return Outcome(_as_json(_function("solver:point_check")(load_problem(doc), list(options["pose"]))))


REGISTRY: dict[str, Runner] = {}


def register(runner: Runner) -> None:
    REGISTRY[runner.kind] = runner


def get(kind: str) -> Runner | None:
    return REGISTRY.get(kind)


def load_plugins(modules: list[str]) -> None:
    """Import each module and call its ``register_runners()``."""
    for name in modules:
        importlib.import_module(name).register_runners()


for _runner in (
    Runner("verify", "solver:verify", prepare_problem, budgeted("solver:verify", sliced="verify")),
    Runner("check", "solver:point_check", prepare_point, run_point_check),
    Runner("map", "solver:map_workspace", prepare_problem, budgeted("solver:map_workspace", sliced="map")),
    Runner("orient", "solver:total_orientation", prepare_problem, budgeted("solver:total_orientation", sliced="orient")),
    Runner("synthesize", "synthesis.loop:synthesize", prepare_spec, run_synthesis),
):
    register(_runner)
