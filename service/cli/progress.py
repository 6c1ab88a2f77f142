"""Live progress and Ctrl-C handling for the long-running commands, in one place.

``wfw verify``, ``wfw map`` and ``wfw orient`` show a transient progress bar on stderr with the
decided volume (:class:`Display`), only when stderr is a terminal and the run lasts longer than
about a second; ``wfw synth`` a live status line per iteration (:class:`SynthDisplay`). Both hand
the solver a cancel check (:class:`Cancel`) that it reads between batches: a first Ctrl-C stops
with a partial result, a second one interrupts at once (status 130; 143 for SIGTERM where the
command asks for it).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import click

from service.cli.common import CliError

#: Seconds of running before the progress display appears.
PROGRESS_DELAY = 1.0

#: Exit status after Ctrl-C and after SIGTERM (128 + the signal number, as a shell reports it).
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143

T = TypeVar("T")


class _Live:
    """A transient rich display on stderr, started on demand, and lines printed above it."""

    def __init__(self) -> None:
        self._progress: Any = None
        self._task: Any = None
        self._lock = threading.Lock()

    def _start_with(self, columns: list[Any], label: str, console: Any = None, **fields: Any) -> None:
        from rich.progress import Progress

        console = console or _stderr_console()
        self._progress = Progress(*columns, console=console, transient=True, refresh_per_second=8)
        self._task = self._progress.add_task(label, total=100.0, **fields)
        self._progress.start()

    def echo(self, message: str) -> None:
        """A line on stderr that does not tear the live display."""
        if self._progress is not None:
            self._progress.console.print(message, markup=False, highlight=False)
        else:
            click.echo(message, err=True)

    def stop(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(file=sys.stderr, force_terminal=True)


class Display(_Live):
    """Progress of a verification or map on stderr: a rich progress bar that appears once the run
    is older than the delay.

    ``enabled`` is decided once (stderr is a terminal). Each report updates the display; the first
    report after the delay starts it. It is transient: erased when the run ends, before the
    answer is printed.
    """

    def __init__(self, enabled: bool, delay: float = PROGRESS_DELAY, label: str = "verify"):
        super().__init__()
        self.enabled = enabled
        self.delay = delay
        self.label = label
        self.started = time.monotonic()

    def __call__(self, p: Any) -> None:
        if not self.enabled:
            return
        if self._progress is None:
            if time.monotonic() - self.started < self.delay:
                return
            self._start()
        self._progress.update(self._task, completed=100.0 * p.volume_decided, stats=counts(p))

    def _start(self) -> None:
        from rich.progress import BarColumn, TextColumn

        console = _stderr_console()
        columns: list[Any] = [BarColumn(bar_width=20)] if console.width >= 110 else []
        columns += [
            TextColumn("{task.percentage:5.1f}% decided"),
            TextColumn("{task.fields[stats]}"),
        ]
        self._start_with(columns, self.label, console, stats="")


_SYNTH_PHASES = {
    "nlp": "Ipopt proposing",
    "proposal": "proposal ready",
    "verify": "verifying",
    "verdict": "judged",
    "done": "done",
}


class SynthDisplay(_Live):
    """Progress of a synthesis on stderr: a live status line on a terminal (rich), plain lines
    (one per iteration) otherwise, nothing when ``quiet``."""

    def __init__(self, live: bool, quiet: bool):
        super().__init__()
        self.live, self.quiet = live, quiet

    def __call__(self, p: Any) -> None:
        if self.quiet:
            return
        with self._lock:
            if p.phase == "verdict":
                self.echo(
                    f"iteration {p.iteration}: delta {p.delta:.4g}, objective {number(p.objective)}, "
                    f"{p.samples} samples, eps {p.eps_position:g}/{p.eps_orientation:g}: verifier says {p.verdict} "
                    f"({p.elapsed:.1f} s)"
                )
            if not self.live:
                return
            if self._progress is None:
                from rich.progress import SpinnerColumn, TextColumn

                self._start_with([SpinnerColumn(), TextColumn("{task.fields[status]}")], "synth", status="starting")
            what = _SYNTH_PHASES[p.phase]
            if p.phase == "verify" and p.verifier is not None:
                v = p.verifier
                what += f": {100 * v.volume_decided:.1f}% decided, {v.boxes:,} boxes, {v.undecided:,} undecided"
            self._progress.update(
                self._task,
                status=(
                    f"iteration {p.iteration}  delta {p.delta:.4g}  objective {number(p.objective)}  "
                    f"{p.samples} samples  {what}  {p.elapsed:.1f} s"
                ),
            )


def number(v: float | None) -> str:
    """A number of a live line, ``-`` for none yet."""
    return "-" if v is None else f"{v:.6g}"


def counts(p: Any) -> str:
    """The live line after its percentage (``100.0% decided ``): at most 64 columns, whatever the
    counts, so that the whole line fits in 80."""
    return (
        f"{short(p.boxes)} boxes {short(p.inside)} in {short(p.outside)} out "
        f"{short(p.undecided)} undecided {short(p.pending)} pending {duration(p.seconds)}"
    )


def duration(seconds: float) -> str:
    """At most 5 characters: 12.3s, 12.6m, 3.43h."""
    if seconds < 60:
        return f"{seconds:.1f}s" if seconds < 9.95 else f"{seconds:.0f}s"
    if seconds < 3600:
        return f"{seconds / 60:.1f}m" if seconds < 597 else f"{seconds / 60:.0f}m"
    return f"{seconds / 3600:.3g}h"


def short(count: int) -> str:
    """A count in at most 5 characters (1234, 12.3k, 1.23M), so that the live line fits in 80 columns."""
    for limit, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if count >= 10 * limit if unit == "k" else count >= limit:
            v = count / limit
            return f"{v:.3g}{unit}" if v < 100 else f"{v:.0f}{unit}"
    return str(count)


class Cancel:
    """Ctrl-C sets a flag that the solver's cancel check reads between batches; a second Ctrl-C
    interrupts at once (exit status 130). With ``sigterm``, SIGTERM interrupts at once too and
    sets ``terminated`` (exit status 143): ``wfw synth`` still writes its best candidate then."""

    def __init__(self, echo: Any = None, sigterm: bool = False) -> None:
        self.requested = False
        self.terminated = False
        self.sigterm = sigterm
        self.echo = echo or (lambda message: click.echo(message, err=True))

    def __call__(self) -> bool:
        return self.requested

    @property
    def exit_status(self) -> int:
        return EXIT_TERMINATED if self.terminated else EXIT_INTERRUPTED

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.echo("cancelling (Ctrl-C again to stop at once) ...")

    def _terminate(self, signum: int, frame: Any) -> None:
        self.terminated = self.requested = True
        raise KeyboardInterrupt

    @contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield  # signals can only be handled in the main thread (e.g. under a test runner)
            return
        previous = {signal.SIGINT: signal.signal(signal.SIGINT, self._handler)}
        if self.sigterm:
            previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._terminate)
        try:
            yield
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)


def check_writable(path: str) -> None:
    parent = Path(path).resolve().parent
    if Path(path).is_dir():
        raise CliError(f"{path}: is a directory")
    if not parent.is_dir():
        raise CliError(f"{path}: cannot write file: directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (Path(path).exists() and not os.access(path, os.W_OK)):
        raise CliError(f"{path}: cannot write file: permission denied")


def run_live(ctx: click.Context, label: str, run: Callable[[Display, Cancel], T]) -> T:
    """``run(display, cancel)`` (which hands both to the solver as ``progress`` and ``cancel``) with
    the progress display on stderr and Ctrl-C handled: a first Ctrl-C cancels (the partial result
    is returned, with a note on stderr), a second one exits at once with status 130."""
    display = Display(enabled=sys.stderr.isatty(), label=label)
    cancel = Cancel(display.echo)
    try:
        with cancel.installed():
            try:
                result = run(display, cancel)
            finally:
                display.stop()
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        ctx.exit(EXIT_INTERRUPTED)
    if cancel.requested:
        click.echo("cancelled: partial result below", err=True)
    return result
