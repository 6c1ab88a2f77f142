"""``wfw serve`` (the API and local workers, one command) and ``wfw worker`` (one more worker, here
or on another machine pointed at the same database and queue).

Registered in the ``wfw`` group through ``COMMANDS``; ``main`` is a group of these two alone. Local
workers are started as ``python -m service worker``: running this module with ``-m`` would import it
twice (once by the ``service.cli`` package, which registers every command).
"""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import threading
import time

import click

from service.cli.common import CliError
from service.cli.extras import require

LOG_LEVELS = click.Choice(["debug", "info", "warning", "error"])
_log_level_option = click.option("--log-level", default="info", show_default=True, type=LOG_LEVELS)


def _settings(command: str):  # -> service.settings.Settings, which needs the service extra
    """The service's settings, or a one-line error (exit status 2) naming the extra or the variable."""
    require("service", command)
    from service.settings import SettingsError, get_settings

    try:
        return get_settings()
    except SettingsError as exc:
        raise CliError(f"bad setting: {exc}") from None


def _logging(level: str) -> None:
    logging.basicConfig(level=level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the worker gets SIGTERM when ``wfw serve`` dies, even by SIGKILL."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - elsewhere the worker's lease expires instead
        pass


class LocalWorkers:
    """Worker processes of ``wfw serve``, restarted when they die, stopped with the server."""

    def __init__(self, count: int, log_level: str):
        self.count, self.log_level = count, log_level
        self.procs: list[subprocess.Popen[bytes]] = []
        self._stopping = threading.Event()
        self._watch = threading.Thread(target=self._watcher, name="local-workers", daemon=True)

    def _spawn(self) -> subprocess.Popen[bytes]:
        # A session of its own: a terminal's Ctrl-C reaches only `wfw serve`, which then stops the
        # workers with SIGTERM (they hand running jobs back at once instead of finishing them).
        cmd = [sys.executable, "-m", "service", "worker", "--log-level", self.log_level]
        linux = sys.platform == "linux"
        return subprocess.Popen(cmd, start_new_session=True, preexec_fn=_die_with_parent if linux else None)

    def start(self) -> None:
        self.procs = [self._spawn() for _ in range(self.count)]
        self._watch.start()

    def _watcher(self) -> None:
        while not self._stopping.wait(1.0):
            for i, proc in enumerate(self.procs):
                if proc.poll() is not None and not self._stopping.is_set():
                    logging.getLogger("wfw.serve").warning(
                        "local worker %d exited with %s; starting another", proc.pid, proc.returncode
                    )
                    self.procs[i] = self._spawn()

    def stop(self, timeout: float = 10.0) -> None:
        self._stopping.set()
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)  # hands its running jobs back to the queue
        deadline = time.monotonic() + timeout
        for proc in self.procs:
            try:
                proc.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@click.command("serve")
@click.option("--host", default="127.0.0.1", show_default=True, help="address to listen on (loopback by default)")
@click.option("--port", default=8000, show_default=True, type=click.IntRange(0, 65535))
@click.option(
    "--workers",
    "workers",
    default=1,
    show_default=True,
    type=click.IntRange(0, 64),
    help="local worker processes to start with the API (0: the API only)",
)
@_log_level_option
def serve(host: str, port: int, workers: int, log_level: str) -> None:
    """Run the REST API and local workers; jobs and queue in WFW_DATA_DIR unless URLs say otherwise."""
    settings = _settings("serve")
    import uvicorn

    from service.app import create_app
    from service.jobs.db import init_db, make_engine

    _logging(log_level)
    engine = make_engine(settings.resolved_database_url)
    init_db(engine)  # before the workers start, so that they do not race to create the tables
    engine.dispose()
    local = LocalWorkers(workers, log_level)
    local.start()
    try:
        uvicorn.run(create_app(settings), host=host, port=port, log_level=log_level, timeout_graceful_shutdown=5)
    finally:
        local.stop()


@click.command("worker")
@click.option(
    "--concurrency",
    "-c",
    default=1,
    show_default=True,
    type=click.IntRange(1, 64),
    help="jobs this process runs at once (each solver run uses its own threads)",
)
@_log_level_option
def worker(concurrency: int, log_level: str) -> None:
    """Run a worker: take jobs from the queue, run them, store their results.

    SIGINT waits for the running jobs (a second one stops at once); SIGTERM hands them back to the
    queue at once.
    """
    settings = _settings("worker")
    from service.jobs.worker import Worker

    _logging(log_level)
    Worker(settings, concurrency).run()


COMMANDS: list[click.Command] = [serve, worker]


@click.group()
def main() -> None:
    """The service commands alone (the ``wfw`` group registers the same ones)."""


for _command in COMMANDS:
    main.add_command(_command)
