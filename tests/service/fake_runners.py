"""A runner plugin for the service tests (``WFW_RUNNER_PLUGINS=fake_runners``): it replaces the
``verify`` runner by a simulation that takes a known time, reports progress, honours cancellation
and answers a valid ``VerifyResult`` -- so that the queue, the store, leases, restarts and
cancellation are tested without depending on the solver's speed. The problem is still validated by
the real ``solver.Problem`` in the API. Options: ``max_boxes`` = number of steps of
``STEP_SECONDS`` each; a problem named ``fail`` raises.
"""

from __future__ import annotations

import time
from typing import Any

from service.jobs import runners
from solver.results import Progress, Stats, VerifyResult

STEP_SECONDS = 0.05


def simulate_verify(
    problem: Any, *, max_boxes: int, time_limit: float, progress: Any, cancel: Any, **_: Any
) -> VerifyResult:
    if problem.name == "fail":
        raise RuntimeError("simulated failure")
    start = time.monotonic()
    steps = min(max_boxes, 100_000)
    status = "complete"
    done = 0
    for done in range(1, steps + 1):
        time.sleep(STEP_SECONDS)
        elapsed = time.monotonic() - start
        progress(
            Progress(
                boxes=done,
                inside=done,
                outside=0,
                undecided=0,
                pending=steps - done,
                volume_decided=done / steps,
                seconds=elapsed,
            )
        )
        if cancel():
            status = "cancelled"
            break
        if elapsed > time_limit:
            status = "time_limit"
            break
    verdict = "true" if status == "complete" else "unknown"
    return VerifyResult(
        verdict=verdict,
        stats=Stats(boxes=done, lps=4 * done, seconds=time.monotonic() - start, threads=1, status=status, inside=done),
    )


RUNNER = runners.Runner(
    "verify", "fake_runners:simulate_verify", runners.prepare_problem, runners.budgeted("fake_runners:simulate_verify")
)


def register_runners() -> None:
    runners.register(RUNNER)
