"""The one settings object of the service, read from ``WFW_*`` environment variables.

Every process of a deployment (the API and each worker) must see the same ``WFW_DATA_DIR`` (or the
same ``WFW_DATABASE_URL`` and ``WFW_REDIS_URL``): they meet only through the database and the queue.
"""

from __future__ import annotations

import hashlib
import os
import re
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, ValidationError, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


DEFAULT_TENANT = "default"
_TENANT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_SHA256 = re.compile(r"^sha256:[0-9a-f]{64}$")


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def parse_api_keys(text: str) -> dict[str, str]:
    """``"alice:k1,bob:sha256:<hex>"`` -> {sha256 of each key: tenant}. A tenant may have several
    keys; a key belongs to one tenant. Errors never repeat a key."""
    out: dict[str, str] = {}
    for i, item in enumerate(p.strip() for p in text.split(",")):
        if not item:
            continue
        tenant, sep, key = item.partition(":")
        tenant = tenant.strip()
        if not sep or not key:
            raise ValueError(f"WFW_API_KEYS item {i + 1}: expected tenant:key")
        if not _TENANT.match(tenant):
            raise ValueError(f"WFW_API_KEYS item {i + 1}: tenant {tenant!r} must be 1 to 64 letters, digits, _ . -")
        digest = key[len("sha256:") :].lower() if _SHA256.match(key.lower()) else hash_key(key)
        if out.setdefault(digest, tenant) != tenant:
            raise ValueError(f"WFW_API_KEYS item {i + 1}: that key is already the key of tenant {out[digest]!r}")
    return out


def _default_data_dir() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "wfw"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="WFW_", extra="ignore", frozen=True, hide_input_in_errors=True)

    # --- where things are kept ------------------------------------------------------------------
    data_dir: Path = Field(default_factory=_default_data_dir, description="SQLite files live here")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default SQLite in data_dir")
    redis_url: str | None = Field(None, description="Huey on Redis; default Huey on SQLite in data_dir")
    queue_name: str = "wfw"
    result_store: Literal["auto", "files", "database"] = Field(
        "auto", description="where box arrays go: files in data_dir/results, or the database; auto: the database "
        "when it is PostgreSQL"
    )

    # --- security -------------------------------------------------------------------------------
    api_key: SecretStr | None = Field(None, description="when set, required as X-API-Key on /v1 (tenant 'default')")
    api_keys: Annotated[SecretStr | None, NoDecode] = Field(
        None,
        description="comma-separated tenant:key pairs (key: the key itself, or sha256:<hex digest of it>); "
        "each key sees only its tenant's jobs",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="comma-separated origins; empty: CORS off"
    )

    # --- limits per request and per job ---------------------------------------------------------
    max_request_bytes: int = Field(2_000_000, ge=1024)
    min_eps: float = Field(1e-4, gt=0, description="lower bound on eps, eps_position, eps_orientation")
    max_boxes: int = Field(20_000_000, ge=1, description="upper bound (and default) of max_boxes")
    max_time_limit: float = Field(3600.0, gt=0, description="upper bound (and default) of time_limit, s")
    max_threads: int = Field(
        default_factory=lambda: os.cpu_count() or 1, ge=1, description="upper bound (and default) of threads"
    )
    max_iterations: int = Field(
        100, ge=1, description="upper bound of a synthesis job's exchange iterations (options.max_iterations)"
    )
    max_active_jobs: int = Field(10_000, ge=1, description="queued + running jobs before 429")
    max_active_jobs_per_tenant: int = Field(
        1_000, ge=1, description="queued + running jobs of one tenant before 429"
    )
    rate_limit: int = Field(0, ge=0, description="requests a minute per tenant on /v1 before 429; 0: no limit")
    max_result_boxes: int = Field(
        5_000_000, ge=0, description="boxes a job's result may store; more: the job fails as too_large, summary kept"
    )

    checkpoint_boxes: int = Field(
        2_097_152,
        ge=0,
        description="verify, map and orient jobs (local engine, no clearance requirement) run in slices of this many boxes and checkpoint after each, so that "
        "a requeued job resumes from its last checkpoint; 0: no checkpoints",
    )

    # --- workers: leases, retries, polling -----------------------------------------------------
    max_attempts: int = Field(2, ge=1, description="runs of a job whose worker was lost, in all")
    heartbeat_seconds: float = Field(2.0, gt=0)
    lease_seconds: float = Field(30.0, gt=0, description="a running job without heartbeat this long is lost")
    sweep_seconds: float = Field(5.0, gt=0, description="how often a worker looks for lost jobs")
    orphan_seconds: float = Field(
        3600.0, gt=0, description="stored results no job names are deleted when this old (at worker start and then "
        "this often)"
    )
    cancel_poll_seconds: float = Field(0.25, gt=0)
    progress_seconds: float = Field(0.5, ge=0, description="least time between stored progress reports")
    poll_max_delay: float = Field(0.5, gt=0, description="longest wait of an idle worker between polls")

    # --- one job over many machines (docs/distributed.md) ------------------------------------------
    engine: Literal["local", "ray"] = Field(
        "local", description="verify, map and orient jobs run on the worker's cores (local) or over a Ray cluster"
    )
    ray_address: str | None = Field(
        None, description="the Ray cluster of engine 'ray'; default RAY_ADDRESS, else a Ray instance the worker starts"
    )

    runner_plugins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="comma-separated modules that register extra job runners"
    )

    @field_validator("cors_origins", "runner_plugins", mode="before")
    @classmethod
    def _comma_list(cls, v: Any) -> Any:
        if isinstance(v, str):
            return [s.strip() for s in v.split(",") if s.strip()]
        return v

    @field_validator("database_url", mode="after")
    @classmethod
    def _check_database_url(cls, v: str | None) -> str | None:
        # At startup rather than at the first query, where it would be a traceback in a worker.
        if v is not None:
            from sqlalchemy.engine import make_url
            from sqlalchemy.exc import ArgumentError, NoSuchModuleError

            try:
                dialect = make_url(v).get_dialect()
            except (ArgumentError, NoSuchModuleError, ValueError) as exc:
                raise ValueError(f"not a database URL SQLAlchemy can use ({str(exc).splitlines()[0]})") from None
            try:
                dialect.import_dbapi()
            except ImportError:
                extra = " (pip install 'wfw[postgres]')" if dialect.name == "postgresql" else ""
                raise ValueError(f"{dialect.name}'s Python driver {dialect.driver} is not installed{extra}") from None
        return v

    @field_validator("redis_url", mode="after")
    @classmethod
    def _check_redis_url(cls, v: str | None) -> str | None:
        if v is not None:
            try:
                import redis  # noqa: F401  (Huey's Redis storage needs it)
            except ImportError:
                raise ValueError("the Python package redis is not installed (pip install 'wfw[redis]')") from None
        return v

    @field_validator("api_keys", mode="after")
    @classmethod
    def _check_api_keys(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None:
            parse_api_keys(v.get_secret_value())
        return v

    # --- derived --------------------------------------------------------------------------------
    @property
    def tenant_keys(self) -> dict[str, str]:
        """sha256 hex digest of each accepted key -> its tenant (empty: no key needed, every
        request is tenant ``default``)."""
        keys = parse_api_keys(self.api_keys.get_secret_value()) if self.api_keys is not None else {}
        if self.api_key is not None:
            digest = hash_key(self.api_key.get_secret_value())
            if keys.get(digest, DEFAULT_TENANT) != DEFAULT_TENANT:
                raise ValueError("WFW_API_KEY is also a key of another tenant in WFW_API_KEYS")
            keys[digest] = DEFAULT_TENANT
        return keys

    @property
    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{self.data_dir / 'jobs.sqlite3'}"

    @property
    def queue_path(self) -> Path:
        return self.data_dir / "queue.sqlite3"


class SettingsError(ValueError):
    """A ``WFW_*`` variable that cannot be used; the message names it, on one line."""


def settings_error(exc: ValidationError) -> SettingsError:
    """One line naming each bad variable (values are not repeated: they may be secrets)."""
    parts = []
    for e in exc.errors(include_url=False, include_input=False):
        name = "WFW_" + str(e["loc"][0]).upper() if e["loc"] else "WFW_*"
        parts.append(f"{name}: {e['msg'].removeprefix('Value error, ')}")
    return SettingsError("; ".join(parts))


@lru_cache
def get_settings() -> Settings:
    """The settings of this process (read once from the environment); bad ones raise
    :class:`SettingsError`."""
    try:
        return Settings()
    except ValidationError as exc:
        raise settings_error(exc) from None
