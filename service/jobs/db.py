"""The jobs table and the engine: SQLite in the data dir by default, any SQLAlchemy URL otherwise.

The tables are created when missing; a column added since a database was created is added to it
(``ALTER TABLE ... ADD COLUMN``, nullable); anything else (a renamed or retyped column) would need a
migration. SQLite runs in
WAL mode with a long busy timeout, so that the API and several workers can write at the same time.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Engine,
    Index,
    Integer,
    LargeBinary,
    String,
    TypeDecorator,
    create_engine,
    event,
    inspect,
    text,
)
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


class UTCDateTime(TypeDecorator[datetime]):
    """Stored as naive UTC (SQLite keeps no zone), always returned timezone-aware."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a UTC column")
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class JobRow(Base):
    """One job. ``seq`` orders and pages; ``id`` is the public name; ``request`` and ``result`` are
    deferred and read only by the calls that need them. ``result`` is the result's summary (its
    box lists empty): the boxes are in the result store under ``result_ref``, and
    ``result_boxes`` counts them per list ({"inside": 812, ...}; see ``service.jobs.results``).
    ``tenant`` owns the job (the tenant of the API key that made it); idempotency keys are unique
    per tenant. A sliced run's last checkpoint is in the result store under ``checkpoint_ref``,
    described by ``checkpoint``; ``resumed_from`` is the checkpoint the current attempt started
    from (see ``service.jobs.checkpoint``)."""

    __tablename__ = "jobs"

    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    id: Mapped[str] = mapped_column(String(36), unique=True)
    kind: Mapped[str] = mapped_column(String(32))
    state: Mapped[str] = mapped_column(String(16))
    request: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True)
    tenant: Mapped[str] = mapped_column(String(64), default="default", server_default="default")
    idempotency_key: Mapped[str | None] = mapped_column(String(255))
    fingerprint: Mapped[str] = mapped_column(String(64))
    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, deferred=True)
    has_result: Mapped[bool] = mapped_column(Boolean, default=False)
    result_ref: Mapped[str | None] = mapped_column(String(255))
    result_boxes: Mapped[dict[str, int] | None] = mapped_column(JSON)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    checkpoint_ref: Mapped[str | None] = mapped_column(String(255))
    checkpoint: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    resumed_from: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer)
    worker: Mapped[str | None] = mapped_column(String(255))
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    __table_args__ = (
        Index("ix_jobs_state_seq", "state", "seq"),
        Index("ix_jobs_kind_seq", "kind", "seq"),
        Index("ix_jobs_tenant_seq", "tenant", "seq"),
        Index("uq_jobs_tenant_idempotency_key", "tenant", "idempotency_key", unique=True),
    )


class ApiKeyRow(Base):
    """An API key of the keys table (``wfw keys``): only the SHA-256 of the key is kept, with the
    tenant it names; ``key_id`` is its public name (for ``list`` and ``revoke``). A revoked key
    stays, with ``revoked_at`` set (see ``service.jobs.keys``)."""

    __tablename__ = "api_keys"

    key_id: Mapped[str] = mapped_column(String(16), primary_key=True)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    tenant: Mapped[str] = mapped_column(String(64))
    label: Mapped[str | None] = mapped_column(String(255))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ResultChunk(Base):
    """One piece of a result's ``.npz`` in the database store: ``ref`` names the result, ``seq``
    orders its pieces (see ``service.jobs.results.DatabaseResultStore``)."""

    __tablename__ = "result_chunks"

    ref: Mapped[str] = mapped_column(String(255), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)


def make_engine(url: str) -> Engine:
    """An engine for ``url``; for SQLite files the folder is created and WAL mode switched on."""
    if url.startswith("sqlite"):
        path = url.split("///", 1)[1] if "///" in url else ""
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"timeout": 60, "check_same_thread": False})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn: Any, _record: Any) -> None:
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA busy_timeout=60000")
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        return engine
    if url.startswith("postgresql"):  # libpq waits for the OS (minutes) on an unreachable host
        return create_engine(url, pool_pre_ping=True, connect_args={"connect_timeout": 10})
    return create_engine(url, pool_pre_ping=True)


def init_db(engine: Engine) -> None:
    """Create the tables when missing and add the columns an older database lacks (two processes
    starting at once may race: retry once)."""
    try:
        Base.metadata.create_all(engine)
        _add_missing_columns(engine)
    except OperationalError:
        Base.metadata.create_all(engine)
        _add_missing_columns(engine)


def _add_missing_columns(engine: Engine) -> None:
    """Columns (nullable, or with a server default) and indexes added since a database was made.
    A database made before tenants keeps its old unique index on ``idempotency_key`` alone on
    SQLite (PostgreSQL's is dropped): there, a key is unique across tenants."""
    for table in Base.metadata.sorted_tables:
        have = {c["name"] for c in inspect(engine).get_columns(table.name)}
        added = False
        for column in table.columns:
            if column.name in have or column.primary_key:
                continue
            default = column.server_default
            if not column.nullable and default is None:
                continue
            kind = column.type.compile(dialect=engine.dialect)
            extra = f" NOT NULL DEFAULT '{default.arg}'" if default is not None else ""  # type: ignore[attr-defined]
            with engine.begin() as conn:
                conn.execute(text(f'ALTER TABLE {table.name} ADD COLUMN "{column.name}" {kind}{extra}'))
            added = True
        if added and table.name == "jobs" and engine.dialect.name == "postgresql":
            with engine.begin() as conn:
                conn.execute(text("ALTER TABLE jobs DROP CONSTRAINT IF EXISTS jobs_idempotency_key_key"))
        if added:
            for index in table.indexes:
                index.create(engine, checkfirst=True)
