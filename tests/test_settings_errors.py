"""Bad ``WFW_*`` settings stop ``wfw serve`` and ``wfw worker`` at once with one line naming the
variable and exit status 2, not a traceback (service/settings.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from commands import ROOT


@pytest.mark.parametrize(
    ("command", "variable", "value", "says"),
    [
        ("serve", "WFW_DATABASE_URL", "bogus://x", "not a database URL"),
        ("worker", "WFW_DATABASE_URL", "bogus://x", "not a database URL"),
        ("serve", "WFW_MIN_EPS", "abc", "valid number"),
        ("worker", "WFW_MIN_EPS", "-1", "greater than 0"),
        ("serve", "WFW_API_KEYS", "alice", "expected tenant:key"),
    ],
)
def test_a_bad_setting_is_one_line_naming_it_and_exit_2(tmp_path, command, variable, value, says):
    env = {**os.environ, "WFW_DATA_DIR": str(tmp_path), variable: value}
    r = subprocess.run(
        [sys.executable, "-m", "service", command, "--port", "0"] if command == "serve" else [sys.executable, "-m", "service", command],
        cwd=ROOT, env=env, capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=120, check=False,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: bad setting: {variable}: ")
    assert says in lines[0]
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())  # nothing was created before the settings were checked


@pytest.mark.parametrize(
    ("variable", "value", "blocked", "says"),
    [
        ("WFW_DATABASE_URL", "postgresql+psycopg://wfw@127.0.0.1:1/wfw", "psycopg", "pip install 'wfw[postgres]'"),
        ("WFW_REDIS_URL", "redis://127.0.0.1:1/0", "redis", "pip install 'wfw[redis]'"),
    ],
)
def test_a_missing_driver_is_one_line_naming_the_extra(tmp_path, variable, value, blocked, says):
    # The driver is made unimportable in the child (as on an install without that extra).
    run = f"import runpy, sys; sys.modules[{blocked!r}] = None; sys.argv = ['wfw', 'worker']; runpy.run_module('service', run_name='__main__')"
    env = {**os.environ, "WFW_DATA_DIR": str(tmp_path), variable: value}
    r = subprocess.run([sys.executable, "-c", run], cwd=ROOT, env=env, capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, timeout=120, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: bad setting: {variable}: "), r.stderr
    assert says in lines[0]
    assert not list(tmp_path.iterdir())
