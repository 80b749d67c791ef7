"""Settings of the service, read from the environment (prefix ``OCQS_``).

Every setting has a safe default: the service binds the loopback address and keeps every
queue, buffer and store bounded. ``OCQS_CORS_ORIGINS`` and ``OCQS_API_KEYS`` take a
comma-separated list (or a JSON list).

The plans are kept in ``OCQS_STORE_URL`` (default ``sqlite:///plans.sqlite3``, a file under
``OCQS_DATA_DIR``, itself by default the user's data directory: ``$XDG_DATA_HOME/ocqs``, else
``~/.local/share/ocqs``; ``%LOCALAPPDATA%\\ocqs`` on Windows), or in Redis
(``redis://HOST:PORT/DB``, shared by replicas, plans expiring after ``OCQS_STORE_TTL`` seconds).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def _default_workers() -> int:
    # Planning is CPU-bound Python + numpy; more threads than cores only adds GIL contention.
    return max(1, min(4, os.cpu_count() or 1))


def default_data_dir() -> Path:
    """The user's data directory for ocqs (XDG on POSIX, LOCALAPPDATA on Windows)."""
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "ocqs"
    base = os.environ.get("XDG_DATA_HOME") or ""
    return (Path(base) if Path(base).is_absolute() else Path.home() / ".local" / "share") / "ocqs"


def _split_list(v):
    if isinstance(v, str):
        v = v.strip()
        if v.startswith("["):
            return json.loads(v)
        return [o.strip() for o in v.split(",") if o.strip()]
    return v


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="OCQS_", extra="ignore")

    host: str = Field("127.0.0.1", description="address `ocqs serve` binds")
    port: int = Field(8000, ge=0, le=65535, description="port `ocqs serve` binds")
    viewer: bool = Field(False, description="start the 3D viewer (viser) in the lifespan, on its own port")
    viewer_port: int = Field(8080, ge=0, le=65535,
                             description="port the viewer asks for (the next free one if busy; /health shows the real one)")
    viewer_host: str = Field("127.0.0.1", description="address the viewer binds")
    viewer_follow: bool = Field(False, description="the viewer shows every plan the store keeps, whichever replica "
                                                   "made it (for one viewer process beside replicas sharing a store)")
    viewer_follow_interval: float = Field(1.0, gt=0, description="seconds between the viewer's looks at the store")
    viewer_example: bool = Field(True, description="with the viewer on, plan the report's PUMA case at start so "
                                                   "that the viewer shows it at once")
    max_request_bytes: int = Field(1 << 20, gt=0, description="largest accepted request body (bytes); more is 413")
    plan_time_budget: float = Field(30.0, gt=0, description="seconds one plan may compute before the client gets 503")
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list,
                                                         description="origins allowed by CORS (none by default)")
    planning_workers: int = Field(default_factory=_default_workers, ge=1, le=64,
                                  description="plans computed at once (one worker process or thread each)")
    planning_pool: Literal["processes", "threads"] = Field(
        "processes", description="where plans compute: worker processes (every core; a plan past the budget is "
                                 "stopped, its process replaced) or threads of the server (one core's worth: the "
                                 "interpreter lock; a plan past the budget runs on to its end)")
    max_queued_plans: int = Field(512, ge=0, description="requests that may wait for a planning worker; more is 503")
    queue_timeout: float = Field(120.0, gt=0, description="seconds a request may wait for a planning worker; then 503")
    gzip_min_bytes: int = Field(1024, ge=0, description="responses of at least this many bytes are gzipped for a "
                                                        "client that sends Accept-Encoding: gzip; 0: never")
    stored_plans: int = Field(32, ge=0, description="recent plans kept for GET /plans/{id}")
    stored_plans_bytes: int = Field(256 << 20, ge=0, description="bound of the kept plans (bytes of JSON)")
    plan_max_age: float = Field(7 * 24 * 3600.0, gt=0, description="seconds a plan is kept at most")
    store_url: str = Field("sqlite:///plans.sqlite3",
                           description="where plans are kept: sqlite:///FILE (FILE under data_dir; "
                                       "sqlite:////absolute/path), redis://HOST:PORT/DB (shared by replicas) "
                                       "or memory:// (this process only)")
    store_ttl: float | None = Field(None, gt=0, description="seconds a plan lives in a redis:// store before Redis "
                                                            "expires it (default: plan_max_age)")
    data_dir: Path = Field(default_factory=default_data_dir,
                           description="folder of the SQLite store (default: the user's data directory)")
    api_keys: Annotated[list[str], NoDecode] = Field(default_factory=list, repr=False,
                                                     description="keys accepted as `Authorization: Bearer KEY`; "
                                                                 "none: the service is open")
    allow_open: bool = Field(False, description="let `ocqs serve` bind a non-loopback address (or the viewer "
                                                "one) without API keys")
    max_samples: int = Field(100_000, gt=0,
                             description="largest number of samples (total_time * sample_rate) a response may carry")
    log_level: str = Field("info", description="uvicorn's log level")

    @field_validator("cors_origins", "api_keys", mode="before")
    @classmethod
    def _split(cls, v):
        return _split_list(v)

    @field_validator("api_keys")
    @classmethod
    def _no_blank_keys(cls, v: list[str]) -> list[str]:
        return [k.strip() for k in v if k.strip()]

    @field_validator("store_url")
    @classmethod
    def _known_store(cls, v: str) -> str:
        from .services.store import check_store_url

        return check_store_url(v.strip())
