"""Campaigns as a designer runs them from a terminal: Ctrl-C stops every worker within seconds
(whether the whole process group or only the campaign got the signal) and leaves no process
behind; every design a campaign writes as certified re-verifies true with ``wfw verify`` in a
separate process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from commands import wfw

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "synthesis"

#: Generous on a loaded 2-core machine: an interrupted worker still writes its best candidate
#: (a picture included), then exits.
STOP_SECONDS = 20


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("whole_group", [True, False], ids=["ctrl-c", "kill-int"])
def test_ctrl_c_stops_every_campaign_worker_within_seconds(tmp_path, whole_group):
    camp = tmp_path / "campaign.yaml"
    # Runs of a minute or more each, more runs than workers: none may start after the Ctrl-C.
    camp.write_text(f"name: stop\nspecs: [{EXAMPLES / 'planar-6.yaml'}]\nseeds: [0, 1, 2]\nworkers: 2\n")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "campaign", str(camp), "-o", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(6)  # the workers well inside their first runs (Ipopt or the verifier)
        workers = _children(proc.pid)
        assert len(workers) >= 2 and proc.poll() is None, "the campaign ended before it could be interrupted"
        sent = time.monotonic()
        if whole_group:
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        else:
            proc.send_signal(signal.SIGINT)  # the campaign alone: it must pass it on
        while any(_alive(p) for p in workers) and time.monotonic() - sent < 120:
            time.sleep(0.1)
        stopped = time.monotonic() - sent
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert stopped < STOP_SECONDS, f"workers still running {stopped:.1f} s after the Ctrl-C"
    assert not [p for p in workers if _alive(p)]
    assert proc.returncode == 130, (proc.returncode, stdout, stderr)
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    # No run started after the Ctrl-C: the third one (queued) has no folder of results.
    results = sorted(out.glob("runs/*/result.json"))
    assert len(results) <= 2, results
    for path in results:
        result = json.loads(path.read_text())
        assert result["stopped_by"] in ("cancelled", "interrupted"), result["stopped_by"]
    summary = (out / "summary.csv").read_text()
    assert "interrupted" in summary


def test_every_design_a_campaign_writes_as_certified_re_verifies_in_a_separate_process(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(
        f"name: reverify\nspecs: [{EXAMPLES / 'point-mass-4.yaml'}, {EXAMPLES / 'planar-4.yaml'}]\n"
        "seeds: [0]\noptions: {max_iterations: 6}\nworkers: 2\n"
    )
    out = tmp_path / "out"
    proc = wfw("campaign", camp, "-o", out, timeout=600)
    assert proc.returncode in (0, 1), (proc.stdout, proc.stderr)
    designs = sorted(out.glob("runs/*/design.yaml"))
    assert len(designs) == 2
    certified = 0
    for design in designs:
        result = json.loads((design.parent / "result.json").read_text())
        header = design.read_text().splitlines()[:5]
        assert any(f"certified: {str(result['certified']).lower()}" in line for line in header), header
        if not result["certified"]:
            continue
        certified += 1
        args = ["verify", design, "--eps-position", repr(result["eps_position"])]
        if result["problem"]["robot"]["kind"] in ("planar", "spatial"):
            args += ["--eps-orientation", repr(result["eps_orientation"])]
        again = wfw(*args)
        assert again.returncode == 0, (design, again.stdout, again.stderr)
        assert "verdict: true" in again.stdout
    assert certified >= 1
