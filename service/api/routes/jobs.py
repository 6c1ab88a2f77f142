"""The jobs resource: submit (202 + Location), list, read, fetch the result, cancel.

The web process only validates, stores, enqueues and answers; workers compute.
"""

from __future__ import annotations

import hashlib
import json
import logging
import uuid
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response
from fastapi.responses import JSONResponse, StreamingResponse

from service.api.deps import QueueDep, ResultsDep, SettingsDep, StoreDep, TenantDep
from service.api.errors import ApiError, problem_responses
from service.api.json_body import JsonBodyRoute
from service.api.limits import apply_limits, limit_synthesis
from service.jobs import runners
from service.jobs.db import JobRow
from service.jobs.results import CHUNK_BYTES, read_rows
from service.jobs.store import FINAL_STATES, IdempotencyConflict, JobStore
from service.models.jobs import JobCheckpoint, JobCreate, JobKind, JobLinks, JobPublic, JobResult, JobsPage, JobState
from service.settings import Settings

log = logging.getLogger("wfw.api")

router = APIRouter(prefix="/jobs", tags=["jobs"], route_class=JsonBodyRoute)

JobId = Annotated[uuid.UUID, Path(description="the job's id")]


def to_public(row: JobRow) -> JobPublic:
    base = f"/v1/jobs/{row.id}"
    return JobPublic(
        id=row.id,
        kind=row.kind,  # type: ignore[arg-type]
        state=row.state,  # type: ignore[arg-type]
        created_at=row.created_at,
        updated_at=row.updated_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
        progress=row.progress,  # type: ignore[arg-type]
        cancel_requested=row.cancel_requested,
        attempts=row.attempts,
        max_attempts=row.max_attempts,
        checkpoint=_checkpoint(row.checkpoint),
        resumed_from=_checkpoint(row.resumed_from),
        error=row.error,  # type: ignore[arg-type]
        result_available=row.has_result,
        links=JobLinks(self=base, result=f"{base}/result", cancel=f"{base}/cancel"),
    )


def _checkpoint(info: dict[str, Any] | None) -> JobCheckpoint | None:
    if not info:
        return None
    return JobCheckpoint.model_validate({k: info.get(k) for k in JobCheckpoint.model_fields})


def _get(store: JobStore, job_id: uuid.UUID, tenant: str) -> JobRow:
    """The tenant's job; 404 when there is none or it is another tenant's (the same answer)."""
    row = store.get(str(job_id), tenant)
    if row is None:
        raise ApiError(404, "not-found", f"no job {job_id}", [{"loc": "path.job_id", "msg": "no such job"}])
    return row


def _fingerprint(kind: str, doc: Any, options: Any) -> str:
    text = json.dumps({"kind": kind, "input": doc, "options": options}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _available_runner(kind: str) -> runners.Runner:
    runner = runners.get(kind)
    reason = f"no runner for kind {kind!r}" if runner is None else runner.unavailable_reason()
    if runner is None or reason is not None:
        raise ApiError(422, "unavailable", reason or "", [{"loc": "kind", "msg": reason or ""}])
    return runner


def _create_or_replay(
    store: JobStore,
    settings: Settings,
    kind: str,
    request: dict[str, Any],
    fingerprint: str,
    key: str | None,
    tenant: str,
) -> tuple[JobRow, bool]:
    """A new queued job, or the job the tenant's Idempotency-Key made before (same request only)."""
    existing = store.get_by_key(key, tenant) if key else None
    if existing is None:
        if store.count_active() >= settings.max_active_jobs:
            raise ApiError(
                429,
                "too-many-jobs",
                f"{settings.max_active_jobs} jobs are queued or running; retry later",
                headers={"Retry-After": "30"},
            )
        if store.count_active(tenant) >= settings.max_active_jobs_per_tenant:
            raise ApiError(
                429,
                "too-many-jobs",
                f"tenant {tenant!r} has {settings.max_active_jobs_per_tenant} jobs queued or running "
                "(WFW_MAX_ACTIVE_JOBS_PER_TENANT); retry when some have finished",
                headers={"Retry-After": "30"},
            )
        try:
            return store.create(
                kind,
                request,
                fingerprint=fingerprint,
                max_attempts=settings.max_attempts,
                idempotency_key=key,
                tenant=tenant,
            )
        except IdempotencyConflict as exc:  # another request with this key won the race
            existing = store.get(exc.job_id, tenant) if exc.job_id else None
    if existing is None or existing.fingerprint != fingerprint:
        job = existing.id if existing is not None else "another job"
        raise ApiError(
            422,
            "idempotency-conflict",
            f"Idempotency-Key already used for job {job} with a different request",
            [{"loc": "header.Idempotency-Key", "msg": "used before with a different request"}],
        )
    return existing, False


_LOCATION = {"Location": {"description": "the job's URL", "schema": {"type": "string"}}}
_JOB_ID = {"job_id": "$response.body#/id"}
_LINKS = {
    "GetJob": {"operationId": "getJob", "parameters": _JOB_ID, "description": "the job's state"},
    "GetJobResult": {"operationId": "getJobResult", "parameters": _JOB_ID, "description": "its result"},
    "CancelJob": {"operationId": "cancelJob", "parameters": _JOB_ID, "description": "cancel it"},
}

EXAMPLE_PROBLEM = {
    "robot": {
        "kind": "planar",
        "anchors": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
        "attachments": [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]],
    },
    "tensions": {"min": 1.0, "max": 50.0},
    "wrenches": {"min": [-10.0, -10.0, -0.5], "max": [10.0, 10.0, 0.5]},
    "workspace": {"min": [-0.05, -0.05, -0.2], "max": [0.05, 0.05, 0.2]},
}
EXAMPLES = {
    "verify": {
        "summary": "verify a planar robot's workspace",
        "value": {"kind": "verify", "problem": EXAMPLE_PROBLEM, "options": {"eps": 0.01, "time_limit": 60}},
    },
    "check": {
        "summary": "the point test as a job",
        "value": {"kind": "check", "problem": EXAMPLE_PROBLEM, "options": {"pose": [0.0, 0.0, 0.0]}},
    },
    "synthesize": {
        "summary": "design a 4-cable point-mass robot (examples/synthesis/point-mass-4.yaml)",
        "value": {
            "kind": "synthesize",
            "spec": {
                "name": "point-mass-4",
                "robot": {"kind": "point2", "anchors": [[1.0, 0.5], [-0.5, 1.0], [-1.0, -0.5], [0.5, -1.0]]},
                "variables": [
                    {"coords": "anchors[0].y", "min": -1.0, "max": 1.0},
                    {"coords": "anchors[1].x", "min": -1.0, "max": 1.0},
                ],
                "ties": [
                    {"coords": "anchors[2].y", "equals": "anchors[0].y", "scale": -1},
                    {"coords": "anchors[3].x", "equals": "anchors[1].x", "scale": -1},
                ],
                "objective": {"anchor_distance": 1.0, "max_tension": 0.01},
                "requirements": {
                    "workspace": {"min": [-0.3, -0.3], "max": [0.3, 0.3]},
                    "wrenches": {"min": [-5.0, -20.0], "max": [5.0, -10.0]},
                    "tensions": {"min": 0.5, "max": 30.0},
                },
                "options": {"ipopt": {"max_iter": 300}},
            },
            "options": {"max_iterations": 10, "time_limit": 120},
        },
    },
}


@router.post(
    "",
    status_code=202,
    summary="Submit a job",
    operation_id="createJob",
    response_model=JobPublic,
    responses={
        202: {
            "description": "queued (or, with a known Idempotency-Key, the job it made)",
            "headers": _LOCATION,
            "links": _LINKS,
        },
        **problem_responses(400, 401, 413, 415, 422, 429),
    },
)
def create_job(
    body: Annotated[JobCreate, Body(openapi_examples=EXAMPLES)],
    response: Response,
    store: StoreDep,
    queue: QueueDep,
    settings: SettingsDep,
    tenant: TenantDep,
    idempotency_key: Annotated[
        str | None,
        Header(min_length=1, max_length=255, description="retries with the same key (per tenant) return the same job"),
    ] = None,
) -> JobPublic:
    runner = _available_runner(body.kind)
    synthesize = body.kind == "synthesize"
    raw = body.spec if synthesize else body.problem  # type: ignore[union-attr]
    try:
        if synthesize:  # the budgets are the spec's: the job's options and the limits go into it
            doc = limit_synthesis(runner.prepare(raw, {}), body.options, settings)
            options: dict[str, Any] = {}
        else:
            options = apply_limits(body.options, settings)
            doc = runner.prepare(raw, options)
    except runners.InputError as exc:
        raise ApiError(422, "invalid", f"invalid {'spec' if synthesize else 'problem'}", exc.errors) from None
    fingerprint = _fingerprint(body.kind, raw, body.options.model_dump(mode="json"))
    row, created = _create_or_replay(
        store, settings, body.kind, {"input": doc, "options": options}, fingerprint, idempotency_key, tenant
    )
    if created:
        try:
            queue.enqueue(row.id)
        except Exception:  # noqa: BLE001 - the job is stored; a worker's sweeper enqueues it again
            log.exception("job %s stored but not enqueued; the sweeper will enqueue it", row.id)
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/v1/jobs/{row.id}"
    return to_public(row)


@router.get(
    "",
    summary="List jobs, newest first",
    operation_id="listJobs",
    response_model=JobsPage,
    responses=problem_responses(401, 422),
)
def list_jobs(
    store: StoreDep,
    tenant: TenantDep,
    state: Annotated[list[JobState] | None, Query(description="only jobs in these states")] = None,
    kind: Annotated[list[JobKind] | None, Query(description="only jobs of these kinds")] = None,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    cursor: Annotated[str | None, Query(pattern=r"^[0-9]{1,18}$", description="from the previous page's next")] = None,
) -> JobsPage:
    rows = store.list_jobs(
        states=state or (),
        kinds=kind or (),
        limit=limit + 1,
        before_seq=int(cursor) if cursor else None,
        tenant=tenant,
    )
    more = len(rows) > limit
    rows = rows[:limit]
    nxt = None
    if more and rows:
        params: list[tuple[str, str | int]] = [("limit", limit), ("cursor", str(rows[-1].seq))]
        params += [("state", s) for s in state or ()] + [("kind", k) for k in kind or ()]
        nxt = f"/v1/jobs?{urlencode(params)}"
    return JobsPage(items=[to_public(r) for r in rows], limit=limit, next=nxt)


@router.get(
    "/{job_id}",
    summary="A job: state, progress, timestamps, error",
    operation_id="getJob",
    response_model=JobPublic,
    responses=problem_responses(401, 404, 422),
)
def get_job(job_id: JobId, store: StoreDep, tenant: TenantDep) -> JobPublic:
    return to_public(_get(store, job_id, tenant))


NPZ = "application/x-npz"
#: Boxes per list in one JSON page of a result, by default and at most.
PAGE_DEFAULT, PAGE_MAX = 10_000, 100_000


def _wants_npz(accept: str | None) -> bool:
    """Whether the Accept header prefers the ``.npz`` of the boxes to JSON (an equal quality: the
    first one listed)."""
    best: dict[str, tuple[float, int]] = {}
    for i, part in enumerate((accept or "").split(",")):
        media, *params = [p.strip() for p in part.split(";")]
        q = 1.0
        for param in params:
            name, _, value = param.partition("=")
            if name.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        media = media.lower()
        if media and (media not in best or q > best[media][0]):
            best[media] = (q, i)
    npz = best.get(NPZ, (0.0, 0))
    json_like = [best[m] for m in ("application/json", "application/*", "*/*") if m in best]
    if npz[0] <= 0:
        return False
    return all(npz[0] > q or (npz[0] == q and npz[1] < i) for q, i in json_like)


def _no_result(row: JobRow) -> ApiError:
    if row.state in ("queued", "running"):
        detail = f"job is {row.state}; its result is available once it has finished"
    elif row.state == "failed":
        detail = f"job failed: {(row.error or {}).get('message', 'no reason recorded')}"
    else:
        detail = f"job {row.state} without a result"
    return ApiError(409, "no-result", detail)


def _stream(f: Any, size: int) -> Any:
    try:
        while chunk := f.read(CHUNK_BYTES):
            yield chunk
    finally:
        f.close()


@router.get(
    "/{job_id}/result",
    summary="The result of a finished job (409 until then); its boxes paged, or as an .npz",
    description=(
        "JSON (the default): the result document with each box list (a map's `inside`, `outside` and "
        "`undecided`, a verdict's `undecided`) cut to `limit` boxes from `offset`; `boxes` gives each list's "
        "total and the URL of the `next` page. With `Accept: application/x-npz`: the boxes as the `.npz` that "
        "`wfw map --output` writes (float64 arrays `{list}_min`, `{list}_max` of shape (k, n)), streamed. A job "
        "that failed as `too_large` (more boxes than the server's `WFW_MAX_RESULT_BOXES`) keeps its summary: "
        "the JSON answer has empty box lists and `boxes.stored` false."
    ),
    operation_id="getJobResult",
    response_model=JobResult,
    responses={
        200: {
            "content": {NPZ: {"schema": {"type": "string", "format": "binary"}}},
            "description": "the result (JSON), or its boxes (application/x-npz)",
        },
        **problem_responses(401, 404, 406, 409, 422),
    },
)
def get_result(
    request: Request,
    job_id: JobId,
    store: StoreDep,
    results: ResultsDep,
    tenant: TenantDep,
    offset: Annotated[int, Query(ge=0, le=10**12, description="first box of each list in this page")] = 0,
    limit: Annotated[int, Query(ge=1, le=PAGE_MAX, description="boxes of each list in this page, at most")] = PAGE_DEFAULT,
) -> Any:
    accept = request.headers.get("accept")  # not a declared parameter: OpenAPI ignores Accept there
    row = _get(store, job_id, tenant)
    too_large = row.state == "failed" and (row.error or {}).get("type") == "too_large"
    if not row.has_result or (row.state == "failed" and not too_large):
        raise _no_result(row)
    if _wants_npz(accept):
        if row.result_ref is None:
            why = (
                "its boxes were not stored (too_large)"
                if too_large
                else "it has no boxes; ask for application/json"
            )
            raise ApiError(406, "no-boxes", f"job {row.id}: no .npz of this result: {why}")
        f = results.open(row.result_ref)
        size = results.size(row.result_ref)
        return StreamingResponse(
            _stream(f, size),
            media_type=NPZ,
            headers={"Content-Length": str(size), "Content-Disposition": f'attachment; filename="{row.id}.npz"'},
        )
    result = store.get_result(row.id)
    if result is None:
        raise _no_result(row)
    page = None
    lists: list[str] = []
    if row.result_boxes is not None:
        total = {name: int(n) for name, n in row.result_boxes.items()}
        stored = row.result_ref is not None
        if stored:
            lists = [name for name, n in total.items() if n > offset]
            for name in lists:
                result[name] = _placeholder(name)
        more = stored and any(n > offset + limit for n in total.values())
        nxt = f"/v1/jobs/{row.id}/result?{urlencode({'offset': offset + limit, 'limit': limit})}" if more else None
        page = {"offset": offset, "limit": limit, "total": total, "stored": stored, "next": nxt}
    document = {"id": row.id, "kind": row.kind, "state": row.state, "result": result, "boxes": page}
    if not lists:
        return JSONResponse(document)
    return StreamingResponse(_json_page(document, lists, results.open(row.result_ref), offset, limit), media_type="application/json")


#: Boxes formatted at a time when a page is written: a page of 100,000 boxes per list held as
#: Python dicts and serialised at once took the API process to 400 MB.
ROWS_PER_CHUNK = 2_000


def _placeholder(name: str) -> str:
    return f"\x00boxes:{name}\x00"


def _json_page(document: dict[str, Any], lists: list[str], f: Any, offset: int, limit: int) -> Any:
    """The JSON text of ``document`` with each list of ``lists`` (a placeholder in it) written from
    the stored arrays a chunk of rows at a time, so that memory stays bounded by the chunk, not
    the page. Floats are written as ``json`` writes them (shortest round-trip form)."""

    text = json.dumps(document, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    try:
        for name in lists:
            head, _, text = text.partition(json.dumps(_placeholder(name)))
            yield head.encode()
            lo = read_rows(f, f"{name}_min", offset, limit)
            hi = read_rows(f, f"{name}_max", offset, limit)
            yield b"["
            for start in range(0, len(lo), ROWS_PER_CHUNK):
                rows = zip(lo[start : start + ROWS_PER_CHUNK].tolist(), hi[start : start + ROWS_PER_CHUNK].tolist())
                chunk = ",".join(json.dumps({"min": a, "max": b}, allow_nan=False, separators=(",", ":")) for a, b in rows)
                yield ((b"," if start else b"") + chunk.encode())
            yield b"]"
        yield text.encode()
    finally:
        f.close()


@router.post(
    "/{job_id}/cancel",
    status_code=202,
    summary="Cancel: at once when queued, at the run's next check when running",
    operation_id="cancelJob",
    response_model=JobPublic,
    responses=problem_responses(401, 404, 409, 422),
)
def cancel_job(job_id: JobId, store: StoreDep, tenant: TenantDep) -> JobPublic:
    row = _get(store, job_id, tenant)
    if row.state in FINAL_STATES and row.state != "cancelled":
        raise ApiError(409, "finished", f"job already {row.state}")
    row = store.request_cancel(row.id) or row
    return to_public(row)
