"""Campaigns: a grid of specifications x seeds x options, run in parallel local processes.

A campaign file (YAML or JSON)::

    name: planar-margins
    specs: [planar-4.yaml]            # paths relative to the campaign file
    seeds: [0, 1]                     # options.seed of each run
    grid:                             # option -> values: every combination is run
      delta: [0.01, 0.03]
    options: {max_iterations: 8}      # common to every run
    workers: 2                        # parallel processes

Every run writes its own folder ``OUTDIR/runs/<run id>/`` (``synthesis.output``); a run whose
``result.json`` is there already, for the same resolved spec and wfw version and unchanged,
is skipped, so an interrupted campaign resumes where it stopped; any other is run again. At the end: ``summary.csv``, ``summary.md``, ``objective_vs_iteration.png`` and
``objective_vs_margin.png`` in OUTDIR.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import re
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from multiprocessing import active_children, get_context
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from solver.errors import ProblemError
from solver.identity import software_version
from solver.problem import load_document, validate_document
from synthesis.output import RESULT, write_outputs
from synthesis.results import SynthesisResult, spec_fingerprint
from synthesis.spec import Options, Spec, errors

COLUMNS = [
    "run", "spec", "seed", "options", "certified", "status", "iterations", "verifier_calls",
    "samples", "objective", "relaxation", "gap", "delta", "ipopt_seconds", "verify_seconds", "total_seconds",
]  # fmt: skip


class Campaign(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str | None = None
    specs: list[str] = Field(min_length=1, description="specification files, relative to the campaign file")
    seeds: list[int] = Field(default_factory=lambda: [0])
    grid: dict[str, list[Any]] = Field(default_factory=dict, description="option name -> values")
    options: dict[str, Any] = Field(default_factory=dict, description="options common to every run")
    workers: int = Field(default_factory=lambda: max(1, min(4, os.cpu_count() or 1)), ge=1)

    @classmethod
    def load(cls, path: str | Path) -> Campaign:
        return validate_document(cls, load_document(path), str(path), "specs, seeds, grid, options, workers", errors=errors)


class Run(BaseModel):
    """One run of a campaign: a spec with its options, and where it goes."""

    id: str
    spec_path: str
    seed: int
    options: dict[str, Any]
    spec: dict[str, Any]
    outdir: str


def plan(campaign: Campaign, base: Path, outdir: Path) -> list[Run]:
    """Every run of the grid, validated (bad specs or options raise ProblemError, naming them)."""
    for key in list(campaign.grid) + list(campaign.options):
        if "." in key and key in campaign.grid:
            continue  # a spec field, checked when applied
        if key not in Options.model_fields:
            loc = f"grid.{key}" if key in campaign.grid else f"options.{key}"
            raise ProblemError.single(f"unknown option (allowed: {', '.join(Options.model_fields)})", loc=loc)
    keys = list(campaign.grid)
    runs, seen = [], set()
    threads = {"threads": max(1, (os.cpu_count() or 1) // campaign.workers)}
    for path in campaign.specs:
        spec_path = (base / path).resolve()
        spec = Spec.load(spec_path)
        for seed, values in itertools.product(campaign.seeds, itertools.product(*campaign.grid.values())):
            chosen = dict(zip(keys, values))
            fields = {k: v for k, v in chosen.items() if "." in k}
            options = {**threads, **campaign.options, **{k: v for k, v in chosen.items() if k not in fields}, "seed": seed}
            try:
                run_spec = with_fields(spec, fields).with_options(**options)
            except ProblemError as exc:
                raise ProblemError(exc.errors, f"{spec_path} with {json.dumps(chosen)}") from None
            rid = _run_id(spec.name or spec_path.stem, seed, chosen)
            if rid in seen:
                raise ProblemError.single(
                    f"two runs would be called {rid!r}: give the specs distinct names", loc="specs"
                )
            seen.add(rid)
            runs.append(
                Run(
                    id=rid,
                    spec_path=str(spec_path),
                    seed=seed,
                    options=chosen,
                    spec=run_spec.model_dump(exclude_unset=True),
                    outdir=str(outdir / "runs" / rid),
                )
            )
    return runs


def with_fields(spec: Spec, fields: dict[str, Any]) -> Spec:
    """The spec with fields set by dotted paths (``requirements.tensions.max``, ``objective.footprint``,
    ``requirements.workspace.max[0]``), validated; a path that does not exist is a ProblemError."""
    if not fields:
        return spec
    d = spec.model_dump(exclude_unset=True)
    for path, value in fields.items():
        node, parts = d, re.findall(r"[^.\[\]]+", path)
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            key: Any = int(part) if part.isdigit() else part
            if isinstance(node, list) and isinstance(key, int) and key < len(node) or isinstance(node, dict) and (key in node or last):
                pass
            else:
                raise ProblemError.single(f"no field {path!r} in the spec", loc=f"grid.{path}")
            if last:
                node[key] = value
            else:
                node = node[key]
    try:
        return Spec.model_validate(d)
    except ValidationError as exc:
        raise ProblemError(errors(exc, Spec)) from None


def _run_id(name: str, seed: int, chosen: dict[str, Any]) -> str:
    parts = [name, f"seed{seed}"] + [f"{k}{v:g}" if isinstance(v, float) else f"{k}{v}" for k, v in chosen.items()]
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", "-".join(parts))


#: In a worker process: a Ctrl-C came (no further run starts), and whether a run is under way.
_interrupted = False
_running = False


def _worker_init() -> None:
    import signal

    signal.signal(signal.SIGINT, _worker_sigint)


def _worker_sigint(signum: int, frame: Any) -> None:
    """Ctrl-C reaches a worker twice (from the terminal's process group and forwarded by the
    campaign, which may also be the only one signalled): the first interrupts the run under way
    (the loop writes its best candidate), any later one only keeps further runs from starting."""
    global _interrupted
    first, _interrupted = not _interrupted, True
    if first and _running:
        raise KeyboardInterrupt


def execute(run: Run) -> dict[str, Any]:
    """Run one synthesis and write its folder (in a worker process); its summary row."""
    global _running
    from synthesis.loop import synthesize

    if _interrupted:  # a run queued to this worker before the Ctrl-C
        raise KeyboardInterrupt
    _running = True
    try:
        # The flag too: casadi turns a Ctrl-C inside Ipopt into a stopped solve, not an exception.
        result = synthesize(Spec.from_dict(run.spec), cancel=lambda: _interrupted)
    finally:
        _running = False
    write_outputs(result, run.outdir)
    return row(run, result)


def synthesize_run(spec: dict[str, Any]) -> SynthesisResult:
    """One synthesis as a Ray task: the result comes back to the driver, which writes the run's
    folder itself (the worker may be another machine, with another disk)."""
    from synthesis.loop import synthesize

    return synthesize(Spec.from_dict(spec))


def finished(run: Run) -> SynthesisResult | None:
    """The run's earlier result, if it answers exactly this run: the same resolved spec (its
    fingerprint), the same wfw version, and unchanged since it was written (its checksum).
    Anything else (a changed spec or option, another version, a broken or edited file) is run again."""
    path = Path(run.outdir) / RESULT
    if not path.is_file():
        return None
    try:
        result = SynthesisResult.model_validate_json(path.read_text())
    except ValueError:
        return None
    current = spec_fingerprint(Spec.from_dict(run.spec))
    if result.spec_fingerprint != current or result.software != software_version():
        return None
    if result.checksum is None or result.checksum != result.content_checksum():
        return None
    if result.stopped_by in ("cancelled", "interrupted"):
        return None  # cut short by the user: run again
    return result


def history(run: Run) -> list[dict[str, Any]]:
    path = Path(run.outdir) / "history.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return []


def row(run: Run, result: SynthesisResult) -> dict[str, Any]:
    t = result.timing
    return {
        "run": run.id,
        "spec": Path(run.spec_path).name,
        "seed": run.seed,
        "options": json.dumps(run.options, sort_keys=True),
        "certified": result.certified,
        "status": result.status,
        "iterations": result.iterations,
        "verifier_calls": result.verifier_calls,
        "samples": result.samples,
        "objective": result.objective,
        "relaxation": result.relaxation,
        "gap": result.gap,
        "delta": result.delta,
        "ipopt_seconds": round(t.ipopt_seconds, 3),
        "verify_seconds": round(t.verify_seconds, 3),
        "total_seconds": round(t.total_seconds, 3),
    }


Event = Literal["skipped", "finished", "failed"]


def run_campaign(
    campaign: Campaign | str | Path,
    outdir: str | Path,
    *,
    workers: int | None = None,
    report: Callable[[Event, Run, dict[str, Any] | str, int, int], Any] | None = None,
    engine: Literal["local", "ray"] = "local",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) a campaign; the summary rows, in plan order. ``report(event, run, row or
    error, done, total)`` is called as each run is skipped, finishes or fails. ``engine="ray"``:
    the runs are Ray tasks on the cluster at ``ray_address`` (docs/distributed.md); the folder,
    the run identities and the resume are the same."""
    from solver.distributed import check_engine

    check_engine(engine, ray_address)
    path = Path(campaign) if not isinstance(campaign, Campaign) else None
    camp = Campaign.load(path) if path is not None else campaign
    base = path.parent if path is not None else Path.cwd()
    out = Path(outdir)
    runs = plan(camp, base, out)
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        return _run(camp, runs, out, workers, report, engine, ray_address)


LOCK = ".campaign.lock"


@contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Keep a second campaign off ``out`` while this one runs (an OS lock: released by the
    system even if this process is killed). A clear error when another holds it."""
    import fcntl

    with open(out / LOCK, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise ProblemError.single(
                f"another campaign is running in this folder ({holder}); wait for it or choose another -o",
                path=str(out),
            ) from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}\n")
        f.flush()
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _run(
    camp: Campaign,
    runs: list[Run],
    out: Path,
    workers: int | None,
    report: Callable[[Event, Run, dict[str, Any] | str, int, int], Any] | None,
    engine: str = "local",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for r in runs:
        done = finished(r)
        if done is None:
            todo.append(r)
        else:
            rows[r.id] = row(r, done)
            if report:
                report("skipped", r, rows[r.id], len(rows), len(runs))
    if todo and engine == "ray":
        _run_on_ray(camp, runs, todo, rows, out, report, ray_address)
    elif todo:
        count = len(rows)
        ctx = get_context("spawn")  # no fork: the verifier's thread pool must not be copied
        with ProcessPoolExecutor(
            max_workers=workers or camp.workers, mp_context=ctx, initializer=_worker_init
        ) as pool:
            pending: dict[Future, Run] = {pool.submit(execute, r): r for r in todo}
            try:
                while pending:
                    ready, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in ready:
                        r = pending.pop(fut)
                        count += 1
                        try:
                            rows[r.id] = fut.result()
                            event, payload = "finished", rows[r.id]
                        except Exception as exc:  # noqa: BLE001 (a crashed run is reported; the others go on)
                            event, payload = "failed", f"{type(exc).__name__}: {exc}"
                            rows[r.id] = unfinished(r, "failed")
                        if report:
                            report(event, r, payload, count, len(runs))
            except KeyboardInterrupt:
                # Forwarded to every worker (a `kill -INT` reaches this process only): each stops
                # its run inside Ipopt or the verifier and starts no other; the summary says which
                # runs were interrupted, and a resume reruns them.
                for child in active_children():
                    try:
                        os.kill(child.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
                pool.shutdown(wait=True, cancel_futures=True)
                for r in pending.values():
                    rows[r.id] = unfinished(r, "interrupted")
                _summarise(camp, runs, rows, out)
                raise
    return _summarise(camp, runs, rows, out)


def _run_on_ray(
    camp: Campaign,
    runs: list[Run],
    todo: list[Run],
    rows: dict[str, dict[str, Any]],
    out: Path,
    report: Callable[[Event, Run, dict[str, Any] | str, int, int], Any] | None,
    ray_address: str | None,
) -> None:
    from solver.distributed import run_tasks

    count = len(rows)
    left = {r.id: r for r in todo}
    # Each run's verifier threads, as planned: the CPUs its task reserves on the cluster.
    cpus = max(1, int(todo[0].spec.get("options", {}).get("threads", 1)))
    tasks = run_tasks(synthesize_run, [r.spec for r in todo], ray_address, cpus=cpus)
    try:
        for i, result, error in tasks:
            r = todo[i]
            left.pop(r.id)
            count += 1
            if error is None:
                write_outputs(result, r.outdir)
                rows[r.id] = row(r, result)
                event, payload = "finished", rows[r.id]
            else:
                event, payload = "failed", f"{type(error).__name__}: {error}"
                rows[r.id] = unfinished(r, "failed")
            if report:
                report(event, r, payload, count, len(runs))
    except KeyboardInterrupt:
        tasks.close()  # cancels the runs still on the cluster; a resume reruns them
        for r in left.values():
            rows[r.id] = unfinished(r, "interrupted")
        _summarise(camp, runs, rows, out)
        raise


def _summarise(camp: Campaign, runs: list[Run], rows: dict[str, dict[str, Any]], out: Path) -> list[dict[str, Any]]:
    ordered = [rows[r.id] for r in runs if r.id in rows]
    write_summary(ordered, out, camp.name)
    plot_campaign(runs, [r for r in ordered if r["status"] not in UNFINISHED], out)
    return ordered


#: Statuses of summary rows of runs without a result (run again when the campaign is resumed).
UNFINISHED = ("failed", "interrupted")


def unfinished(run: Run, status: str) -> dict[str, Any]:
    """The summary row of a run that left no result."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update(run=run.id, spec=Path(run.spec_path).name, seed=run.seed, options=json.dumps(run.options, sort_keys=True))
    row.update(certified=False, status=status)
    return row


def write_summary(rows: list[dict[str, Any]], out: Path, name: str | None = None) -> None:
    with open(out / "summary.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    fmt = lambda v: f"{v:.6g}" if isinstance(v, float) else ("-" if v is None else str(v))
    lines = [f"# Campaign {name}" if name else "# Campaign", ""]
    certified = sum(bool(r["certified"]) for r in rows)
    lines += [f"{certified} of {len(rows)} runs certified.", ""]
    lines += ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(fmt(r[c]).replace("|", "\\|") for c in COLUMNS) + " |" for r in rows]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def plot_campaign(runs: list[Run], rows: list[dict[str, Any]], out: Path) -> None:
    """Objective against iteration (one line per run) and against the margin delta."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    by_id = {r["run"]: r for r in rows}
    figs = {}
    for key, xlabel in (("iteration", "exchange iteration"), ("margin", "tension margin delta")):
        fig = Figure(figsize=(7, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.set_xlabel(xlabel)
        ax.set_ylabel("objective")
        figs[key] = (fig, ax)
    for run in runs:
        if run.id not in by_id:
            continue
        points = [(h["iteration"], h["delta"], h["objective"]) for h in history(run) if h.get("objective") is not None]
        if not points:
            continue
        it, delta, obj = zip(*points)
        certified = bool(by_id[run.id]["certified"])
        line = figs["iteration"][1].plot(it, obj, marker="o", markersize=3, label=run.id)[0]
        figs["iteration"][1].plot(
            it[-1], obj[-1], marker="*" if certified else "x", markersize=10, color=line.get_color()
        )
        ax = figs["margin"][1]
        ax.scatter(delta, obj, s=10, color=line.get_color(), alpha=0.4)
        final = by_id[run.id]
        if final["objective"] is not None:
            style = {"facecolors": line.get_color()} if certified else {"facecolors": "none"}
            ax.scatter([final["delta"]], [final["objective"]], s=60, edgecolors=line.get_color(), label=run.id, **style)
    for key, (fig, ax) in figs.items():
        if ax.lines or ax.collections:
            ax.legend(fontsize=7)
        ax.set_title("final: star/filled = certified, x/hollow = not" if key else "", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / f"objective_vs_{key}.png", dpi=110)
    plot_tradeoffs(runs, by_id, out)


def plot_tradeoffs(runs: list[Run], by_id: dict[str, dict[str, Any]], out: Path) -> None:
    """For each swept spec field with numbers (``grid: {requirements.tensions.max: [...]}``):
    ``tradeoff_<field>.png``, the objective of every run against the field's value, certified runs
    filled, and the best certified objective at each value joined: the trade-off a designer reads."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fields = dict.fromkeys(k for r in runs for k, v in r.options.items() if "." in k and isinstance(v, (int, float)))
    for field in fields:
        points = [
            (float(r.options[field]), by_id[r.id]["objective"], bool(by_id[r.id]["certified"]))
            for r in runs
            if r.id in by_id and by_id[r.id]["objective"] is not None and field in r.options
        ]
        if not points:
            continue
        fig = Figure(figsize=(6.4, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        for certified, label, style in ((True, "certified", {}), (False, "not certified", {"facecolors": "none"})):
            xs = [(x, y) for x, y, c in points if c is certified]
            if xs:
                ax.scatter(*zip(*xs), s=40, edgecolors="tab:blue", label=label, **style)
        best: dict[float, float] = {}
        for x, y, c in points:
            if c:
                best[x] = min(y, best.get(x, y))
        if best:
            ax.plot(*zip(*sorted(best.items())), color="tab:blue", linewidth=1.0, label="best certified")
        ax.set_xlabel(field)
        ax.set_ylabel("objective")
        ax.set_title(f"objective against {field}", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"tradeoff_{re.sub(r'[^A-Za-z0-9._-]+', '_', field)}.png", dpi=110)
