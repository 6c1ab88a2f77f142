"""`wfw verify`, run for real in a subprocess: exit statuses 0 (true), 1 (false), 3 (unknown),
2 (bad input); the JSON result document; resuming from an --output file; progress on stderr only,
and only on a terminal; Ctrl-C cancels and still prints the partial result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from solver import examples

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
TRUE_FILE = EXAMPLES / "planar-hp-0.1.yaml"  # true at eps 0.01 (the paper's Section VIII-A)
FALSE_FILE = EXAMPLES / "planar-hp0.2.yaml"  # false


@pytest.fixture(scope="module")
def big_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A verification far from decided within a few boxes or seconds: cube8 s=0.3 built to 1 cm."""
    path = tmp_path_factory.mktemp("big") / "cube8-s0.3-tol0.01.yaml"
    examples.cube8(0.3, tolerance=0.01).save(path)
    return path


def wfw(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``python -m service verify ...`` from the repository root, stdout and stderr apart."""
    return subprocess.run(
        [sys.executable, "-m", "service", "verify", *map(str, args)],
        check=False,
        cwd=ROOT,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=timeout,
    )


def document(proc: subprocess.CompletedProcess[str]) -> dict:
    """stdout of a --json run parses as one JSON document, nothing else."""
    return json.loads(proc.stdout)


def assert_clean_error(proc: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert errors, proc.stderr
    for fragment in fragments:
        assert any(fragment in line for line in errors), (fragment, proc.stderr)


def assert_box(box: dict, n: int) -> None:
    assert set(box) == {"min", "max"}
    assert len(box["min"]) == len(box["max"]) == n
    assert all(lo <= hi for lo, hi in zip(box["min"], box["max"]))


# --- exit statuses and what is printed -------------------------------------------------------------
def test_true_verdict_exits_0_and_prints_verdict_and_statistics():
    proc = wfw(TRUE_FILE, "--eps", "0.01")
    assert proc.returncode == 0, proc.stderr
    assert "verdict: true" in proc.stdout
    stats = next(line for line in proc.stdout.splitlines() if line.startswith("stats:"))
    for word in ("boxes", "lps", "seconds", "threads", "status complete"):
        assert word in stats
    assert proc.stderr == ""


def test_false_verdict_exits_1_and_prints_the_witness_box_pose_and_wrench():
    proc = wfw(FALSE_FILE, "--eps", "0.01")
    assert proc.returncode == 1, proc.stderr
    assert "verdict: false" in proc.stdout
    lines = [line.strip() for line in proc.stdout.splitlines()]
    for head in ("box ", "pose ", "wrench "):
        assert any(line.startswith(head) for line in lines), (head, proc.stdout)
    assert "confirmed" in proc.stdout and "NOT confirmed" not in proc.stdout


def test_tiny_box_budget_gives_unknown_exit_3_with_the_undecided_count(big_file: Path):
    proc = wfw(big_file, "--max-boxes", "20")
    assert proc.returncode == 3, proc.stderr
    assert "verdict: unknown" in proc.stdout
    assert "undecided:" in proc.stdout and "box_limit" in proc.stdout


def test_time_limit_gives_unknown_exit_3(big_file: Path):
    proc = wfw(big_file, "--time-limit", "0.2", "--json")
    assert proc.returncode == 3, proc.stderr
    doc = document(proc)
    assert doc["verdict"] == "unknown"
    assert doc["stats"]["status"] == "time_limit"
    assert doc["undecided"]


# --- bad input: status 2, one clean message ---------------------------------------------------------
def test_missing_problem_file_exits_2(tmp_path):
    assert_clean_error(wfw(tmp_path / "nope.yaml"), "nope.yaml")


def test_invalid_problem_file_exits_2_naming_the_field(tmp_path):
    path = tmp_path / "bad.yaml"
    text = TRUE_FILE.read_text().replace("max: 50.0", "max: -50.0")
    assert text != TRUE_FILE.read_text()
    path.write_text(text)
    assert_clean_error(wfw(path), "tensions")


def test_malformed_problem_file_exits_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("robot: [\n")
    assert_clean_error(wfw(path), "bad.yaml")


@pytest.mark.parametrize(
    "option",
    [("--eps", "0"), ("--eps", "-1"), ("--eps", "inf"), ("--eps-position", "nan"), ("--max-boxes", "0"),
     ("--time-limit", "0"), ("--threads", "-1"), ("--bisection", "sideways")],
)  # fmt: skip
def test_bad_options_exit_2(option):
    assert_clean_error(wfw(TRUE_FILE, *option))


def test_unreadable_resume_file_exits_2(tmp_path):
    assert_clean_error(wfw(TRUE_FILE, "--resume", tmp_path / "missing.json"), "resume", "missing.json")


def test_resume_file_that_is_not_a_result_exits_2(tmp_path):
    path = tmp_path / "junk.json"
    path.write_text(json.dumps({"verdict": "maybe"}))
    assert_clean_error(wfw(TRUE_FILE, "--resume", path), "resume")


def test_resume_file_of_another_dimension_exits_2(tmp_path, big_file: Path):
    result = tmp_path / "cube.json"
    assert wfw(big_file, "--max-boxes", "5", "--output", result).returncode == 3
    assert_clean_error(wfw(TRUE_FILE, "--resume", result), "resume")


def test_output_into_a_missing_directory_exits_2_before_running(tmp_path):
    assert_clean_error(wfw(TRUE_FILE, "--output", tmp_path / "no" / "such" / "r.json"), "r.json")


# --- the JSON document -----------------------------------------------------------------------------
def test_json_document_of_a_false_verdict_has_the_witness_fields():
    proc = wfw(FALSE_FILE, "--eps", "0.01", "--json")
    assert proc.returncode == 1, proc.stderr
    doc = document(proc)
    assert {"verdict", "witness", "undecided", "stats"} <= set(doc)
    assert doc["verdict"] == "false"
    w = doc["witness"]
    assert {"box", "pose", "wrench"} <= set(w)
    assert_box(w["box"], 3)
    assert all(lo <= x <= hi for lo, x, hi in zip(w["box"]["min"], w["pose"], w["box"]["max"]))
    # The wrench is a vertex of the required box [+-10, +-10, +-0.5].
    assert [abs(f) for f in w["wrench"]] == [10.0, 10.0, 0.5]
    assert doc["undecided"] == []


def test_json_document_of_a_true_verdict_has_the_stats_fields():
    proc = wfw(TRUE_FILE, "--eps", "0.01", "--json", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    doc = document(proc)
    assert doc["verdict"] == "true"
    assert doc["witness"] is None
    assert doc["undecided"] == []
    stats = doc["stats"]
    assert {"boxes", "lps", "seconds", "threads"} <= set(stats)
    assert stats["boxes"] > 0 and stats["lps"] > 0 and stats["seconds"] >= 0
    assert stats["threads"] == 1
    assert stats["status"] == "complete"


def test_json_document_of_an_unknown_verdict_lists_the_undecided_boxes(big_file: Path):
    proc = wfw(big_file, "--max-boxes", "20", "--json")
    assert proc.returncode == 3, proc.stderr
    doc = document(proc)
    assert doc["verdict"] == "unknown" and doc["witness"] is None
    assert doc["undecided"]
    for box in doc["undecided"]:
        assert_box(box, 6)
    assert doc["stats"]["status"] == "box_limit"
    assert doc["stats"]["boxes"] <= 20 + 128  # the budget, give or take one batch


def test_output_file_holds_the_same_document_as_json_stdout(tmp_path):
    out = tmp_path / "r.json"
    proc = wfw(FALSE_FILE, "--json", "--output", out)
    assert proc.returncode == 1
    assert json.loads(out.read_text()) == document(proc)


@pytest.mark.parametrize("bisection", ["largest", "round-robin"])
@pytest.mark.parametrize("threads", ["1", "2"])
def test_verdict_does_not_depend_on_threads_or_bisection_rule(threads, bisection):
    proc = wfw(TRUE_FILE, "--eps", "0.01", "--threads", threads, "--bisection", bisection, "--json")
    assert proc.returncode == 0, proc.stderr
    assert document(proc)["verdict"] == "true"


# --- resume --------------------------------------------------------------------------------------
def test_resume_from_an_output_file_finishes_with_the_single_run_verdict(tmp_path):
    partial = tmp_path / "partial.json"
    first = wfw(TRUE_FILE, "--eps", "0.01", "--max-boxes", "50", "--output", partial)
    assert first.returncode == 3, first.stderr
    saved = json.loads(partial.read_text())
    assert saved["verdict"] == "unknown" and saved["undecided"]

    resumed = wfw(TRUE_FILE, "--eps", "0.01", "--resume", partial, "--json")
    assert resumed.returncode == 0, resumed.stderr
    single = wfw(TRUE_FILE, "--eps", "0.01", "--json")
    assert document(resumed)["verdict"] == document(single)["verdict"] == "true"


def test_resume_with_a_finer_resolution_from_a_coarse_unknown(tmp_path):
    coarse = tmp_path / "coarse.json"
    first = wfw(TRUE_FILE, "--eps", "0.2", "--output", coarse, "--json")
    doc = document(first)
    if doc["verdict"] != "unknown":  # the coarse run may already decide; then resuming returns it
        pytest.skip(f"coarse run already decided: {doc['verdict']}")
    assert first.returncode == 3
    resumed = wfw(TRUE_FILE, "--eps", "0.01", "--resume", coarse, "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert document(resumed)["verdict"] == "true"


def test_resume_of_a_decided_result_prints_it_again(tmp_path):
    done = tmp_path / "done.json"
    assert wfw(FALSE_FILE, "--output", done, "--json").returncode == 1
    again = wfw(FALSE_FILE, "--resume", done, "--json")
    assert again.returncode == 1
    assert document(again)["verdict"] == "false"


def test_resume_from_a_json_stdout_document(tmp_path):
    proc = wfw(TRUE_FILE, "--eps", "0.01", "--max-boxes", "50", "--json")
    assert proc.returncode == 3
    saved = tmp_path / "saved.json"
    saved.write_text(proc.stdout)
    assert wfw(TRUE_FILE, "--eps", "0.01", "--resume", saved).returncode == 0


# --- progress: stderr only, terminal only, after about a second ------------------------------------
def _run_with_terminal_stderr(args: list[str], until: str | None = None, then_signal: int | None = None):
    """Run ``wfw verify`` with stderr on a pseudo-terminal and stdout on a pipe.

    If ``until`` is given, wait for it to appear on the terminal and then send ``then_signal``.
    Returns (returncode, stdout, terminal text).
    """
    pty = pytest.importorskip("pty")
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "verify", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=slave,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    os.close(slave)
    seen = bytearray()
    appeared = threading.Event()

    def read() -> None:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO once the child closes its end
                break
            if not chunk:
                break
            seen.extend(chunk)
            if until is not None and until.encode() in seen:
                appeared.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        if until is not None:
            assert appeared.wait(60), f"{until!r} never appeared on stderr: {bytes(seen)!r}"
            if then_signal is not None:
                proc.send_signal(then_signal)
        stdout, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(5)
        os.close(master)
    return proc.returncode, stdout, seen.decode(errors="replace")


def test_long_run_on_a_terminal_shows_progress_on_stderr_and_only_json_on_stdout(big_file: Path):
    code, stdout, terminal = _run_with_terminal_stderr([str(big_file), "--time-limit", "2.5", "--json"])
    assert code == 3
    assert json.loads(stdout)["verdict"] == "unknown"  # stdout is the document alone
    assert "% decided" in terminal and "boxes" in terminal and "pending" in terminal
    assert "% decided" not in stdout


def test_short_run_on_a_terminal_shows_no_progress():
    code, stdout, terminal = _run_with_terminal_stderr([str(TRUE_FILE), "--eps", "0.01", "--json"])
    assert code == 0
    assert json.loads(stdout)["verdict"] == "true"
    assert "% decided" not in terminal


def test_long_run_without_a_terminal_writes_nothing_to_stderr(big_file: Path):
    proc = wfw(big_file, "--time-limit", "1.5", "--json")
    assert proc.returncode == 3
    assert proc.stderr == ""
    assert document(proc)["verdict"] == "unknown"


def test_ctrl_c_cancels_and_prints_the_partial_result_with_exit_3(big_file: Path):
    start = time.monotonic()
    code, stdout, terminal = _run_with_terminal_stderr(
        [str(big_file), "--time-limit", "60", "--json"], until="% decided", then_signal=signal.SIGINT
    )
    assert code == 3, terminal
    assert time.monotonic() - start < 30  # it stopped at the signal, not at the time limit
    doc = json.loads(stdout)
    assert doc["verdict"] == "unknown"
    assert doc["stats"]["status"] == "cancelled"
    assert doc["undecided"]
    assert "Traceback" not in terminal and "cancelled" in terminal


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs a named pipe")
def test_ctrl_c_while_the_problem_is_still_loading_exits_130(tmp_path: Path):
    # A named pipe whose writer never finishes: `wfw verify` is still reading the problem when
    # Ctrl-C arrives, before any progress or cancel handling of the run is installed.
    fifo = tmp_path / "endless.yaml"
    os.mkfifo(fifo)
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "verify", str(fifo)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    writer = None
    try:
        deadline = time.monotonic() + 60
        while writer is None:  # opening without blocking succeeds once the command has the pipe open
            try:
                writer = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, "wfw verify never opened the file"
                time.sleep(0.05)
        os.write(writer, b"name: still loading\n")
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if writer is not None:
            os.close(writer)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stdout == ""
    assert stderr.strip() == "interrupted"  # no traceback, no click "Aborted!"


def test_the_live_progress_line_fits_in_80_columns_whatever_the_counts():
    from service.cli.progress import counts
    from solver import Progress

    huge = Progress(
        boxes=987_654_321, inside=123_456_789, outside=98_765_432, undecided=12_345_678,
        pending=1_234_567, volume_decided=0.999, seconds=12_345.6,
    )  # fmt: skip
    line = f"{100 * huge.volume_decided:5.1f}% decided " + counts(huge)
    assert len(line) <= 80, (len(line), line)
    assert "988M boxes" in line and "123M in" in line
