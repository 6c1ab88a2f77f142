"""The API key check, as a pure ASGI middleware: a request to ``/v1`` without the right
``X-API-Key`` gets 401 before anything reads, parses or validates its body (no CPU spent on an
unauthenticated request, and no 400 or 422 telling it what the body should look like).

Each key belongs to a tenant (``WFW_API_KEYS`` pairs, ``WFW_API_KEY`` for tenant ``default``, or a
row of the keys table made with ``wfw keys add``: ``service.jobs.keys``); the tenant of the request's key is put in the request's state (``request.state.tenant``), and every job
route works on that tenant's jobs only. Keys are kept as sha256 digests and compared in constant
time, every one of them. A server without keys has one tenant, ``default``.

The ``require_api_key`` dependency (``service.api.deps``) declares the key in the OpenAPI document;
this middleware is what enforces it.
"""

from __future__ import annotations

import hmac
import logging
from typing import Any

from sqlalchemy.exc import SQLAlchemyError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.requests import Request
from starlette.types import ASGIApp, Receive, Scope, Send

from service.api.errors import RETRY_AFTER_SECONDS, problem_response
from service.settings import DEFAULT_TENANT, hash_key
from service.models.problem_detail import FieldError

PREFIX = "/v1"

log = logging.getLogger("wfw.api")


def key_error(key: str | None) -> tuple[str, list[dict[str, str]]]:
    """The detail and field errors of a 401."""
    return (
        "missing or wrong API key: send it in the X-API-Key header",
        [{"loc": "header.X-API-Key", "msg": "missing" if key is None else "wrong key"}],
    )


def key_matches(key: str | None, expected: str) -> bool:
    return key is not None and hmac.compare_digest(key.encode(), expected.encode())


def tenant_of(key: str | None, keys: dict[str, str]) -> str | None:
    """The tenant of ``key`` among ``keys`` (sha256 hex digest -> tenant); ``default`` when the
    server has no keys; None for a missing or wrong key."""
    if not keys:
        return DEFAULT_TENANT
    if key is None:
        return None
    digest = hash_key(key)
    found = None
    for known, tenant in keys.items():  # all of them, so the time does not tell which matched
        if hmac.compare_digest(known, digest):
            found = tenant
    return found


def _key_table(scope: Scope) -> Any:
    """The keys table of the app serving this request (None before its lifespan opened it)."""
    services = getattr(getattr(scope.get("app"), "state", None), "services", None)
    return getattr(services, "keys", None)


class ApiKeyGuard:
    def __init__(self, app: ASGIApp, keys: dict[str, str]):
        self.app, self.keys = app, keys

    async def _tenant(self, scope: Scope, key: str | None) -> str | None:
        """The request's tenant: by the static keys, then by the keys table; ``default`` when the
        server has no key anywhere; None (401) otherwise."""
        if self.keys:
            found = tenant_of(key, self.keys)
            if found is not None:
                return found
        table = _key_table(scope)
        if table is None:
            return None if self.keys else DEFAULT_TENANT
        if key is not None:
            found = await run_in_threadpool(table.tenant_of, key)
            if found is not None:
                return found
        if self.keys or await run_in_threadpool(table.any_keys):
            return None
        return DEFAULT_TENANT

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not _guarded(scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        key = Headers(scope=scope).get("x-api-key")
        try:
            tenant = await self._tenant(scope, key)
        except SQLAlchemyError as exc:  # the keys table is in the job database: down is 503
            log.error("database unavailable while checking an API key: %s", exc)
            response = problem_response(
                Request(scope),
                503,
                "unavailable",
                "the job database does not answer; retry later",
                headers={"Retry-After": str(RETRY_AFTER_SECONDS)},
            )
            await response(scope, receive, send)
            return
        if tenant is not None:
            scope.setdefault("state", {})["tenant"] = tenant
            await self.app(scope, receive, send)
            return
        detail, errors = key_error(key)
        response = problem_response(
            Request(scope),
            401,
            "unauthorized",
            detail,
            [FieldError(**e) for e in errors],
            headers={"WWW-Authenticate": "ApiKey"},
        )
        await response(scope, receive, send)


def _guarded(path: str) -> bool:
    return path == PREFIX or path.startswith(PREFIX + "/")
