"""Typed dependencies: the settings, the job store, the queue, the result store and the API key check.

They are ``async`` because they do not block: FastAPI would run a plain ``def`` dependency in its
thread pool, one hop per dependency and request.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader

from service.api.auth import key_error, tenant_of
from service.api.errors import ApiError
from service.jobs.keys import KeyTable
from service.jobs.queue import JobQueue
from service.jobs.results import ResultStore
from service.jobs.store import JobStore
from service.settings import DEFAULT_TENANT, Settings


@dataclass
class Services:
    """What the app opens at start (in its lifespan) and closes at the end."""

    store: JobStore
    queue: JobQueue
    results: ResultStore
    keys: KeyTable | None = None


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_services(request: Request) -> Services:
    return request.app.state.services


async def get_store(services: Annotated[Services, Depends(get_services)]) -> JobStore:
    return services.store


async def get_queue(services: Annotated[Services, Depends(get_services)]) -> JobQueue:
    return services.queue


async def get_results(services: Annotated[Services, Depends(get_services)]) -> ResultStore:
    return services.results


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]
ResultsDep = Annotated[ResultStore, Depends(get_results)]

_api_key_header = APIKeyHeader(
    name="X-API-Key", auto_error=False, description="required on every /v1 route when the server sets WFW_API_KEY or WFW_API_KEYS; names the tenant"
)


async def require_api_key(
    request: Request, key: Annotated[str | None, Security(_api_key_header)]
) -> None:
    """Declares the key in the OpenAPI document. The check that counts runs before the body is
    read (``service.api.auth.ApiKeyGuard``); this one is a second line for routes mounted elsewhere,
    and sets the request's tenant when the guard did not."""
    if getattr(request.state, "tenant", None) is not None:  # the guard found it (keys table included)
        return
    tenant = tenant_of(key, request.app.state.tenant_keys)
    if tenant is None:
        detail, errors = key_error(key)
        raise ApiError(401, "unauthorized", detail, errors, headers={"WWW-Authenticate": "ApiKey"})
    request.state.tenant = tenant


async def get_tenant(request: Request) -> str:
    """The tenant of the request's API key (set by the key check)."""
    return str(getattr(request.state, "tenant", DEFAULT_TENANT))


TenantDep = Annotated[str, Depends(get_tenant)]


def _query_names(dependant: Any) -> set[str]:
    names = {p.alias for p in dependant.query_params}
    for sub in dependant.dependencies:
        names |= _query_names(sub)
    return names


async def reject_unknown_query(request: Request) -> None:
    """A query parameter the route does not declare is an error (a typo must not be ignored)."""
    route = request.scope.get("route")
    dependant = getattr(route, "dependant", None)
    allowed = _query_names(dependant) if dependant is not None else set()
    unknown = sorted(set(request.query_params) - allowed)
    if unknown:
        raise ApiError(
            422,
            "invalid",
            f"unknown query parameter(s): {', '.join(unknown)}",
            [{"loc": f"query.{name}", "msg": "unknown query parameter"} for name in unknown],
        )
