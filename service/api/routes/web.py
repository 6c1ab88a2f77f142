"""The web page of ``wfw serve``: ``/`` (service/web/, no external CDN), and two helpers of the page
under ``/v1``, where the API key guard covers them like every job route: a problem or spec file's
text parsed to its document (``POST /v1/web/parse``), and a finished job's result drawn
(``GET /v1/web/jobs/{id}/picture``) with :mod:`solver.plot` (maps and verdicts) or
:func:`synthesis.output.plot_geometry` (a synthesized design).

None of these is part of the API's contract: they are left out of the OpenAPI document, and the
page uses the documented ``/v1/jobs`` routes for everything else.
"""

from __future__ import annotations

import io
import tempfile
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, FastAPI, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from service.api.deps import ResultsDep, StoreDep, TenantDep
from service.api.errors import ApiError
from service.api.routes.jobs import JobId, _get, _no_result

WEB_DIR = Path(str(resources.files("service") / "web"))
MEDIA = {"png": "image/png", "svg": "image/svg+xml"}

page = APIRouter(include_in_schema=False)
api = APIRouter(prefix="/web", include_in_schema=False)


def plotly_js() -> Path | None:
    """plotly.js as the plotly Python package ships it, or None without plotly (no 3-D then)."""
    try:
        path = Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))
    except ModuleNotFoundError:
        return None
    return path if path.is_file() else None


@page.get("/")
async def index() -> FileResponse:
    return FileResponse(WEB_DIR / "index.html", media_type="text/html")


@page.get("/web/plotly.min.js")
async def plotly_script() -> Response:
    path = plotly_js()
    if path is None:
        raise ApiError(404, "not-found", "plotly is not installed on this server: no 3-D plots")
    return FileResponse(path, media_type="text/javascript")


@api.post("/parse")
async def parse(request: Request) -> JSONResponse:
    """The YAML or JSON text of a problem or spec file -> its document (YAML is a superset of JSON)."""
    import yaml

    text = (await request.body()).decode("utf-8", errors="replace")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ApiError(422, "invalid", f"not YAML or JSON{where}: {getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, dict):
        raise ApiError(422, "invalid", "expected a mapping (a problem or a synthesis spec) at the top of the file")
    kind = "synthesize" if "variables" in doc else "verify"
    return JSONResponse({"document": doc, "kind": kind})


@api.get("/jobs/{job_id}/picture")
def picture(
    job_id: JobId,
    store: StoreDep,
    results: ResultsDep,
    tenant: TenantDep,
    format: Annotated[Literal["png", "svg", "plotly"], Query()] = "svg",
    view: Annotated[Literal["2d", "3d"] | None, Query()] = None,
) -> Response:
    """The picture of a finished job: a map or verdict over the workspace with the robot, or the
    geometry of a synthesized design. ``plotly``: the interactive figure as plotly JSON."""
    row = _get(store, job_id, tenant)
    doc = store.get_result(row.id)
    if doc is None or row.state in ("queued", "running", "failed"):  # failed: its boxes are not kept
        raise _no_result(row)
    if row.kind == "check":
        raise ApiError(409, "no-picture", "a point test has no picture; its result lists the tensions")
    if row.kind == "synthesize":
        if format == "plotly":
            raise ApiError(406, "no-picture", "a synthesized design is drawn as png or svg")
        return _geometry(doc, format)
    from solver import plot
    from solver.errors import WfwError
    from solver.problem import Problem

    request = store.get_request(row.id) or {}
    problem = Problem.from_dict(request["input"]) if isinstance(request.get("input"), dict) else None
    result = _with_boxes(plot.load_any(doc), row, results)
    try:
        if format == "plotly":
            if view is None:  # interactive: in 3-D, unless the robot moves in a plane without turning
                view = "2d" if problem is not None and problem.kind == "point2" else "3d"
            try:
                fig = plot.interactive_figure(result, problem, view=view)
            except ModuleNotFoundError:
                raise ApiError(406, "no-picture", "plotly is not installed on this server: no 3-D plots") from None
            return Response(fig.to_json(), media_type="application/json")
        return _figure_response(plot.plot(result, problem, view=view), format)
    except WfwError as exc:  # e.g. view=3d of a point2 robot
        raise ApiError(422, "invalid", str(exc)) from None


def _with_boxes(result: Any, row: Any, results: Any) -> Any:
    """The result with its box lists, which the store keeps apart from the summary (an .npz)."""
    if row.result_ref is None:
        return result
    import numpy as np

    from solver.results import Boxes

    with results.open(row.result_ref) as f:
        content = io.BytesIO(f.read())  # the database store's reader does not seek as np.load wants
    with np.load(content, allow_pickle=False) as data:
        for name in type(result)._box_fields:
            if f"{name}_min" in data.files:
                setattr(result, name, Boxes(np.asarray(data[f"{name}_min"]), np.asarray(data[f"{name}_max"])))
    return result


def _figure_response(fig: Any, format: str) -> Response:
    buf = io.BytesIO()
    fig.savefig(buf, format=format, dpi=110, bbox_inches="tight")
    return Response(buf.getvalue(), media_type=MEDIA[format])


def _geometry(doc: dict[str, Any], format: str) -> Response:
    from solver.problem import Problem
    from synthesis.output import plot_geometry

    problem = Problem.from_dict(doc["problem"])
    title = f"{'certified' if doc.get('certified') else 'not certified'} design"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"geometry.{format}"
        plot_geometry(problem, path, title=title)
        return Response(path.read_bytes(), media_type=MEDIA[format])


def install(app: FastAPI, v1: APIRouter) -> None:
    """The page and its scripts on ``app``; its two helpers on the ``/v1`` router ``v1``."""
    app.include_router(page)
    app.mount("/web", StaticFiles(directory=WEB_DIR), name="web")
    v1.include_router(api)

