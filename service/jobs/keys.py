"""The keys table: API keys kept in the job database (beside ``WFW_API_KEYS``), managed with
``wfw keys add/list/revoke`` (``service.cli.keys``) and read by the API's key check
(``service.api.auth``).

A key is ``wfw_`` and 32 random bytes (URL-safe base64); the table keeps its SHA-256 only, so a
leaked database does not leak keys, and ``add`` shows a new key once. A revoked key stays in the
table (``revoked_at``), so that its id keeps naming it and a server whose keys were all revoked
does not fall back to needing none: a server needs keys as soon as it has any, in ``WFW_API_KEY``,
``WFW_API_KEYS`` or this table.
"""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import Engine, exists, select, update
from sqlalchemy.orm import Session

from service.jobs.db import ApiKeyRow, utcnow
from service.settings import _TENANT, hash_key

KEY_PREFIX = "wfw_"


@dataclass(frozen=True)
class KeyInfo:
    """What ``list`` shows of a key (never the key, nor its hash)."""

    key_id: str
    tenant: str
    label: str | None
    created_at: datetime
    revoked_at: datetime | None


class KeyTable:
    #: Seconds for which "does the table hold any key" is remembered (asked on requests that
    #: bring no key the static keys know); a lookup of a key is never cached, so a revocation
    #: takes effect at the next request.
    ANY_TTL = 2.0

    def __init__(self, engine: Engine):
        self.engine = engine
        self._any: tuple[float, bool] | None = None
        self._lock = threading.Lock()

    def add(self, tenant: str, label: str | None = None) -> tuple[str, KeyInfo]:
        """A new key for ``tenant``: (the key, shown once; its info)."""
        if not _TENANT.match(tenant):
            raise ValueError(f"tenant {tenant!r} must be 1 to 64 letters, digits, _ . - (starting with a letter or digit)")
        if label is not None and len(label) > 255:
            raise ValueError("label: at most 255 characters")
        key = KEY_PREFIX + secrets.token_urlsafe(32)
        row = ApiKeyRow(
            key_id=secrets.token_hex(6), key_hash=hash_key(key), tenant=tenant, label=label, created_at=utcnow()
        )
        with Session(self.engine, expire_on_commit=False) as s, s.begin():
            s.add(row)
        self._any = None
        return key, _info(row)

    def list(self, include_revoked: bool = False) -> list[KeyInfo]:
        q = select(ApiKeyRow).order_by(ApiKeyRow.tenant, ApiKeyRow.created_at)
        if not include_revoked:
            q = q.where(ApiKeyRow.revoked_at.is_(None))
        with Session(self.engine) as s:
            return [_info(r) for r in s.scalars(q)]

    def revoke(self, key_id: str) -> bool:
        """Revoke the key ``key_id``; False when there is no such key or it was revoked before."""
        with Session(self.engine) as s, s.begin():
            done = s.execute(
                update(ApiKeyRow)
                .where(ApiKeyRow.key_id == key_id, ApiKeyRow.revoked_at.is_(None))
                .values(revoked_at=utcnow())
            )
            return done.rowcount == 1

    def tenant_of(self, key: str) -> str | None:
        """The tenant of a key that is in the table and not revoked, else None (looked up by its
        digest: a unique index, so the time does not depend on which keys exist)."""
        with Session(self.engine) as s:
            q = select(ApiKeyRow.tenant).where(ApiKeyRow.key_hash == hash_key(key), ApiKeyRow.revoked_at.is_(None))
            return s.scalars(q).one_or_none()

    def any_keys(self) -> bool:
        """Whether the table holds any key, revoked ones included."""
        now = time.monotonic()
        cached = self._any
        if cached is not None and now - cached[0] < self.ANY_TTL:
            return cached[1]
        with Session(self.engine) as s:
            found = bool(s.scalar(select(exists().select_from(ApiKeyRow))))
        with self._lock:
            self._any = (now, found)
        return found


def _info(row: ApiKeyRow) -> KeyInfo:
    return KeyInfo(row.key_id, row.tenant, row.label, row.created_at, row.revoked_at)
