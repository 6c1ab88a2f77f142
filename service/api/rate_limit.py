"""A request rate limit per tenant (``WFW_RATE_LIMIT`` requests per minute; 0: none), as a pure
ASGI middleware inside the API key check (which names the tenant) and outside everything that reads
the body: a tenant over its rate gets 429 with ``Retry-After`` before any work is done for it.

A token bucket per tenant: it holds at most one minute's worth of requests and refills at the
rate, so a tenant may burst up to its rate and then goes at it. The buckets are in the memory of
each API process: with several API processes, each allows the rate (a shared limit would need a
store the processes share, e.g. Redis; see service/README-service.md).
"""

from __future__ import annotations

import math
import threading
import time

from starlette.requests import Request
from starlette.types import ASGIApp, Receive, Scope, Send

from service.api.auth import _guarded
from service.api.errors import problem_response
from service.settings import DEFAULT_TENANT


class Buckets:
    """Token buckets by tenant; ``clock`` is monotonic seconds."""

    def __init__(self, per_minute: int, clock=time.monotonic):  # type: ignore[no-untyped-def]
        self.capacity = float(per_minute)
        self.rate = per_minute / 60.0
        self.clock = clock
        self._state: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def take(self, tenant: str) -> float:
        """0 when the tenant may go on (a token taken), else the seconds until it may."""
        now = self.clock()
        with self._lock:
            tokens, at = self._state.get(tenant, (self.capacity, now))
            tokens = min(self.capacity, tokens + (now - at) * self.rate)
            if tokens >= 1.0:
                self._state[tenant] = (tokens - 1.0, now)
                return 0.0
            self._state[tenant] = (tokens, now)
            return (1.0 - tokens) / self.rate


class RateLimit:
    def __init__(self, app: ASGIApp, per_minute: int):
        self.app = app
        self.buckets = Buckets(per_minute) if per_minute > 0 else None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self.buckets is None or scope["type"] != "http" or not _guarded(scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        tenant = str(scope.get("state", {}).get("tenant", DEFAULT_TENANT))
        wait = self.buckets.take(tenant)
        if wait <= 0:
            await self.app(scope, receive, send)
            return
        retry = max(1, math.ceil(wait))
        response = problem_response(
            Request(scope),
            429,
            "rate-limited",
            f"more than {int(self.buckets.capacity)} requests a minute from tenant {tenant!r}; retry in {retry} s",
            headers={"Retry-After": str(retry)},
        )
        await response(scope, receive, send)
