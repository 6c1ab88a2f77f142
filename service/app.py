"""The FastAPI application: ``create_app(settings)`` wires routers, errors, limits and CORS.

Run it with ``wfw serve`` (API plus a local worker), or any ASGI server:
``uvicorn --factory service.app:create_app``. Building the app touches no database; its lifespan
opens the store and the queue.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import metadata
from typing import Any

from fastapi import APIRouter, Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from service.api import errors
from service.api.auth import ApiKeyGuard
from service.api.body_limit import BodyLimit
from service.api.rate_limit import RateLimit
from service.api.deps import Services, reject_unknown_query, require_api_key
from service.api.openapi import build_openapi
from service.api.routes import check, docs, health, jobs, web
from service.jobs import runners
from service.jobs.db import init_db, make_engine
from service.jobs.keys import KeyTable
from service.jobs.queue import JobQueue, make_huey
from service.jobs.results import make_result_store
from service.jobs.store import JobStore
from service.settings import Settings, get_settings

API_VERSION = "1"

DESCRIPTION = """Guaranteed wrench-feasible workspace verification for cable-driven parallel robots.

Jobs (`/v1/jobs`) are queued, kept in a database and run by workers; they report progress, can be
cancelled and keep their results (box lists paged, or as an `.npz`). `/v1/check` is a synchronous
exact point test. Errors are `application/problem+json` documents naming the field at fault. When
the server sets `WFW_API_KEY` or `WFW_API_KEYS`, every `/v1` route needs a key in the `X-API-Key`
header; each key belongs to a tenant, which sees only its own jobs.
"""


def _version() -> str:
    try:
        return metadata.version("wfw")
    except metadata.PackageNotFoundError:
        return "0+unknown"


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings: Settings = app.state.settings
    runners.load_plugins(settings.runner_plugins)
    engine = make_engine(settings.resolved_database_url)
    init_db(engine)
    queue = JobQueue(make_huey(settings))
    app.state.services = Services(
        store=JobStore(engine), queue=queue, results=make_result_store(settings, engine), keys=KeyTable(engine)
    )
    try:
        yield
    finally:
        queue.close()
        engine.dispose()


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is None:
        app.openapi_schema = build_openapi(app, API_VERSION, key_required=bool(app.state.tenant_keys))
    return app.openapi_schema


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(
        title="wfw",
        version=API_VERSION,
        description=DESCRIPTION,
        lifespan=_lifespan,
        docs_url=None,  # served by service.api.routes.docs, with local assets
        redoc_url=None,
        dependencies=[Depends(reject_unknown_query)],
    )
    app.state.settings = settings
    errors.install(app)
    app.add_middleware(BodyLimit, max_bytes=settings.max_request_bytes)
    # Outside the body limit and everything that reads the body: no key, no work.
    app.state.tenant_keys = settings.tenant_keys
    app.add_middleware(RateLimit, per_minute=settings.rate_limit)  # inside the key check: per tenant
    app.add_middleware(ApiKeyGuard, keys=app.state.tenant_keys)
    if settings.cors_origins:  # off by default; outermost, so that error answers carry its headers
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["Content-Type", "X-API-Key", "Idempotency-Key"],
            expose_headers=["Location"],
        )
    app.include_router(health.router)
    docs.install(app)
    v1 = APIRouter(prefix="/v1", dependencies=[Depends(require_api_key)])
    v1.include_router(jobs.router)
    v1.include_router(check.router)
    web.install(app, v1)  # the page at /; its helpers under /v1, outside the schema
    app.include_router(v1)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app
