"""Service settings, built in one place from command-line arguments and an environment mapping."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

DEFAULT_DATABASE_URL = "sqlite:///gcs.db"
TOKEN_VARIABLE = "GCS_TOKEN"


@dataclass(frozen=True)
class Settings:
    """Where the service listens, where it stores its records, who may call it, how it plans."""

    host: str = "127.0.0.1"
    port: int = 8000
    database_url: str = DEFAULT_DATABASE_URL
    # The bearer token stays out of repr() so it never reaches a log line.
    token: str | None = field(default=None, repr=False)
    plan_workers: int = 2

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be 0..65535, got {self.port}")
        if not 1 <= self.plan_workers <= 64:
            raise ValueError(f"plan_workers must be 1..64, got {self.plan_workers}")
        if not self.database_url:
            raise ValueError("database_url must not be empty")
        if self.token is not None and not self.token.strip():
            raise ValueError("token must not be blank")


def settings_from(args: Any, environ: Mapping[str, str]) -> Settings:
    """Settings from parsed arguments (any object with optional attributes) and an environment.

    A --token argument wins over GCS_TOKEN; an empty GCS_TOKEN counts as unset.
    """
    defaults = Settings()

    def arg(name: str, default: Any) -> Any:
        value = getattr(args, name, None)
        return default if value is None else value

    token = arg("token", None) or environ.get(TOKEN_VARIABLE) or None
    return Settings(
        host=arg("host", defaults.host),
        port=int(arg("port", defaults.port)),
        database_url=arg("db", defaults.database_url),
        token=token,
        plan_workers=int(arg("plan_workers", defaults.plan_workers)),
    )
