"""`gcs serve`: the REST planning service over uvicorn."""

from __future__ import annotations

import argparse
import os
from typing import TextIO


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `gcs serve`."""
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8000, help="TCP port to listen on")
    p.add_argument("--db", metavar="URL", default=None,
                   help="SQLAlchemy database URL (default sqlite:///gcs.db)")
    p.add_argument("--token", default=None,
                   help="bearer token clients must send (default: GCS_TOKEN, else generated)")
    p.add_argument("--plan-workers", type=int, default=None,
                   help="planning worker processes (default 2)")


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Serve until interrupted; 2 when the settings or the database are refused."""
    import uvicorn

    from api.app import create_app
    from api.db import SchemaError, check_database
    from api.settings import settings_from

    try:
        settings = settings_from(args, os.environ)
        # Refuse an unusable database with one clear line, before uvicorn starts.
        check_database(settings.database_url)
    except (ValueError, SchemaError) as exc:
        print(f"gcs serve: error: {exc}", file=stderr)
        return 2
    app = create_app(settings, announce=stdout)
    print(f"gcs serve: http://{settings.host}:{settings.port}/ (docs at /docs), "
          f"database {settings.database_url}", file=stdout, flush=True)
    server = uvicorn.Server(uvicorn.Config(app, host=settings.host, port=settings.port,
                                           log_level="info"))
    server.run()
    return 0 if server.started else 1
