"""The `serve` and `worker` commands as the `wfw` group registers them (``COMMANDS``)."""

from __future__ import annotations

from click.testing import CliRunner

from service.cli.serve import COMMANDS, main


def test_serve_and_worker_are_the_exposed_commands() -> None:
    assert [c.name for c in COMMANDS] == ["serve", "worker"]


def test_serve_listens_on_loopback_port_8000_by_default() -> None:
    serve = {c.name: c for c in COMMANDS}["serve"]
    defaults = {p.name: p.default for p in serve.params}
    assert defaults["host"] == "127.0.0.1" and defaults["port"] == 8000 and defaults["workers"] == 1


def test_help_describes_the_options() -> None:
    runner = CliRunner()
    serve = runner.invoke(main, ["serve", "--help"])
    assert serve.exit_code == 0 and "--host" in serve.output and "--workers" in serve.output
    worker = runner.invoke(main, ["worker", "--help"])
    assert worker.exit_code == 0 and "--concurrency" in worker.output


def test_a_bad_option_is_a_usage_error() -> None:
    result = CliRunner().invoke(main, ["serve", "--port", "99999"])
    assert result.exit_code == 2
