"""Dependencies the routes declare: a database session, the job runner, the telemetry hub and
the bearer token.

The token comes in the Authorization header. Routes a browser opens without being able to set
headers (an EventSource, a link to a file) are marked with `accepts_query_token` and also take
it as `?token=`; a token in a URL can end up in access logs and browser history, so every
other route refuses it there.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable, Iterator
from typing import Annotated, Any, TypeVar

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import Engine
from sqlalchemy.orm import Session

from api.jobs import JobRunner
from api.telemetry import TelemetryHub

_bearer = HTTPBearer(auto_error=False, description="the service token (GCS_TOKEN)")
QUERY_TOKEN_DESCRIPTION = ("the service token, for clients that cannot send an Authorization "
                           "header (a browser's EventSource); the header wins when both come")
F = TypeVar("F", bound=Callable[..., Any])


def accepts_query_token(endpoint: F) -> F:
    """Mark a route whose token may also come as the `token` query parameter."""
    endpoint.accepts_query_token = True  # type: ignore[attr-defined]
    return endpoint


def get_engine(request: Request) -> Engine:
    """The engine the running service opened."""
    return request.app.state.engine


def get_session(engine: Annotated[Engine, Depends(get_engine)]) -> Iterator[Session]:
    """A session for one request, closed afterwards."""
    with Session(engine) as session:
        yield session


def get_runner(request: Request) -> JobRunner:
    """The plan job runner of the running service."""
    return request.app.state.runner


def get_hub(request: Request) -> TelemetryHub:
    """The telemetry hub of the running service."""
    return request.app.state.hub


def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Refuse a request without the service's bearer token."""
    expected: str = request.app.state.token
    given: str | None = None
    if credentials is not None and credentials.scheme.lower() == "bearer":
        given = credentials.credentials
    elif getattr(request.scope.get("endpoint"), "accepts_query_token", False):
        given = request.query_params.get("token")
    if given is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED,
                            detail="missing bearer token: send 'Authorization: Bearer <token>'",
                            headers={"WWW-Authenticate": "Bearer"})
    # Constant-time comparison, so response timing says nothing about the token.
    if not secrets.compare_digest(given.encode(), expected.encode()):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail="invalid bearer token",
                            headers={"WWW-Authenticate": "Bearer"})


SessionDep = Annotated[Session, Depends(get_session)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
HubDep = Annotated[TelemetryHub, Depends(get_hub)]
