"""api.db: fresh databases get the tables, unknown ones are refused untouched, SQLite tuning."""

from __future__ import annotations

import hashlib
import sqlite3
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.orm import Session

from api.db import (
    SCHEMA_VERSION,
    SQLITE_BUSY_TIMEOUT_MS,
    STOPPED_WHILE_PLANNING,
    AreaRecord,
    PlanRecord,
    SchemaError,
    check_database,
    fail_interrupted_plans,
    open_database,
)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_fresh_database_gets_tables_and_the_schema_version(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    engine = open_database(url)
    try:
        with engine.connect() as conn:
            assert conn.execute(text("SELECT version FROM schema_version")).scalar_one() \
                == SCHEMA_VERSION
            tables = {r[0] for r in conn.execute(
                text("SELECT name FROM sqlite_master WHERE type='table'"))}
        assert {"areas", "zones", "vehicles", "plans", "plan_vehicles"} <= tables
    finally:
        engine.dispose()
    # Opening it again keeps the one version row.
    assert check_database(url) == SCHEMA_VERSION


def test_sqlite_connections_use_wal_and_a_busy_timeout(tmp_path: Path) -> None:
    engine = open_database(f"sqlite:///{tmp_path / 'wal.db'}")
    try:
        with engine.connect() as conn:
            assert conn.execute(text("PRAGMA journal_mode")).scalar_one() == "wal"
            assert conn.execute(text("PRAGMA busy_timeout")).scalar_one() \
                == SQLITE_BUSY_TIMEOUT_MS
            assert conn.execute(text("PRAGMA foreign_keys")).scalar_one() == 1
    finally:
        engine.dispose()


def _database_with_version(path: Path, version: int) -> None:
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE schema_version (id INTEGER PRIMARY KEY, version INTEGER)")
    conn.execute("INSERT INTO schema_version VALUES (1, ?)", (version,))
    conn.execute("CREATE TABLE areas (id INTEGER PRIMARY KEY, future_column TEXT)")
    conn.commit()
    conn.close()


def test_newer_schema_is_refused_and_the_file_is_not_touched(tmp_path: Path) -> None:
    path = tmp_path / "newer.db"
    _database_with_version(path, SCHEMA_VERSION + 1)
    before = _digest(path)
    with pytest.raises(SchemaError, match=f"newer schema version {SCHEMA_VERSION + 1}"):
        open_database(f"sqlite:///{path}")
    assert _digest(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["newer.db"]


def test_unknown_older_schema_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "older.db"
    _database_with_version(path, 0)
    with pytest.raises(SchemaError, match="unknown schema version 0"):
        open_database(f"sqlite:///{path}")


def test_a_database_of_another_program_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.db"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY)")
    conn.commit()
    conn.close()
    before = _digest(path)
    with pytest.raises(SchemaError, match="not a gcs database"):
        open_database(f"sqlite:///{path}")
    assert _digest(path) == before


def test_an_unusable_url_is_a_schema_error() -> None:
    with pytest.raises(SchemaError, match="cannot use database URL"):
        open_database("nosuchdialect://x")


def test_in_memory_sqlite_works_for_any_thread() -> None:
    engine = open_database("sqlite://")
    try:
        with Session(engine) as session:
            session.add(AreaRecord(name="a", document={"rows": 1}))
            session.commit()
        with Session(engine) as session:
            assert session.query(AreaRecord).count() == 1
    finally:
        engine.dispose()


def test_interrupted_plans_are_marked_failed(tmp_path: Path) -> None:
    engine = open_database(f"sqlite:///{tmp_path / 'jobs.db'}")
    try:
        with Session(engine) as session:
            area = AreaRecord(name="a", document={"rows": 1})
            session.add(area)
            session.flush()
            for status in ("queued", "running", "done", "failed"):
                session.add(PlanRecord(area_id=area.id, status=status, params={},
                                       area_document={}))
            session.commit()
        assert fail_interrupted_plans(engine) == [1, 2]
        with Session(engine) as session:
            plans = session.query(PlanRecord).order_by(PlanRecord.id).all()
            assert [p.status for p in plans] == ["failed", "failed", "done", "failed"]
            assert [p.error for p in plans] == [STOPPED_WHILE_PLANNING] * 2 + [None, None]
            assert plans[0].finished_at is not None and plans[2].finished_at is None
    finally:
        engine.dispose()


def test_sqlalchemy_url_other_than_a_file(tmp_path: Path) -> None:
    # Any SQLAlchemy URL: the same check reads through a plain engine without the pragmas.
    url = f"sqlite+pysqlite:///{tmp_path / 'driver.db'}"
    open_database(url).dispose()
    engine = create_engine(url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM schema_version")).scalar_one() == 1
    engine.dispose()
