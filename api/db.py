"""Storage: SQLAlchemy models, the schema-version check, and the engine with SQLite tuning."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Engine,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    create_engine,
    event,
    inspect,
    select,
)
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, SQLAlchemyError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, relationship
from sqlalchemy.pool import StaticPool

# Bump when the tables change; a database written by a newer service is never touched.
SCHEMA_VERSION = 1
# How long a SQLite writer waits for another writer's lock before giving up.
SQLITE_BUSY_TIMEOUT_MS = 10_000

PLAN_STATUSES = ("queued", "running", "done", "failed")
STOPPED_WHILE_PLANNING = "service stopped while planning"


class SchemaError(RuntimeError):
    """A database this service must not use (unknown or newer schema, or not ours at all)."""


def utc_now() -> dt.datetime:
    """The current time, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


class Base(DeclarativeBase):
    """Declarative base of every stored table."""

    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class SchemaVersion(Base):
    """The single row naming the schema version the tables follow."""

    __tablename__ = "schema_version"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    version: Mapped[int] = mapped_column(Integer)


class AreaRecord(Base):
    """An operational area: its document (without zones) and its zones as rows."""

    __tablename__ = "areas"
    # AUTOINCREMENT so an id of a deleted area is never handed out again.
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    document: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    zones: Mapped[list[ZoneRecord]] = relationship(
        back_populates="area", cascade="all, delete-orphan", order_by="ZoneRecord.id")


class ZoneRecord(Base):
    """A restricted zone of an area, in local metres."""

    __tablename__ = "zones"
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    area_id: Mapped[int] = mapped_column(ForeignKey("areas.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    polygon_m: Mapped[list[Any]] = mapped_column(JSON)
    area: Mapped[AreaRecord] = relationship(back_populates="zones")


class VehicleRecord(Base):
    """A registered vehicle; its signing key is kept here and nowhere else."""

    __tablename__ = "vehicles"
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    url: Mapped[str] = mapped_column(String(500))
    sysid: Mapped[int] = mapped_column(Integer)
    signing_key_hex: Mapped[str | None] = mapped_column(String(64), default=None)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utc_now)

    def __repr__(self) -> str:
        # Never show the key, even in a debugger or a log of this object.
        return f"VehicleRecord(id={self.id!r}, name={self.name!r}, url={self.url!r})"


class PlanRecord(Base):
    """A planning job and, once done, its plan.json, verification and convergence history."""

    __tablename__ = "plans"
    __table_args__ = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    area_id: Mapped[int] = mapped_column(ForeignKey("areas.id"), index=True)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    progress_label: Mapped[str] = mapped_column(String(200), default="")
    error: Mapped[str | None] = mapped_column(Text, default=None)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    area_document: Mapped[dict[str, Any]] = mapped_column(JSON)
    plan_json: Mapped[str | None] = mapped_column(Text, default=None)
    verification: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    history: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    started_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), default=None)
    vehicles: Mapped[list[PlanVehicle]] = relationship(
        cascade="all, delete-orphan", order_by="PlanVehicle.position")


class PlanVehicle(Base):
    """Which registered vehicle flies the plan's vehicle at `position` (uav1 is position 0)."""

    __tablename__ = "plan_vehicles"

    plan_id: Mapped[int] = mapped_column(ForeignKey("plans.id", ondelete="CASCADE"),
                                         primary_key=True)
    position: Mapped[int] = mapped_column(Integer, primary_key=True)
    vehicle_id: Mapped[int] = mapped_column(ForeignKey("vehicles.id"), index=True)


def _is_sqlite(url: str) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


def _is_sqlite_memory(url: str) -> bool:
    u = make_url(url)
    return u.get_backend_name() == "sqlite" and u.database in (None, "", ":memory:")


def _set_sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    try:
        # WAL lets readers go on while a plan result is written; the busy timeout makes
        # concurrent writers wait instead of failing with "database is locked".
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
    finally:
        cursor.close()


def _engine(url: str) -> Engine:
    kwargs: dict[str, Any] = {}
    if _is_sqlite(url):
        # Routes run on a thread pool; SQLite connections are handed between its threads.
        kwargs["connect_args"] = {"check_same_thread": False}
        if _is_sqlite_memory(url):
            # One shared connection, or every checkout would see a different empty database.
            kwargs["poolclass"] = StaticPool
    try:
        engine = create_engine(url, **kwargs)
    except (ArgumentError, ImportError) as exc:
        raise SchemaError(f"cannot use database URL {_safe_url(url)}: {exc}") from None
    if _is_sqlite(url):
        event.listen(engine, "connect", _set_sqlite_pragmas)
    return engine


def _safe_url(url: str) -> str:
    try:
        return make_url(url).render_as_string(hide_password=True)
    except ArgumentError:
        return "<unparseable URL>"


def stored_schema_version(engine: Engine) -> int | None:
    """The schema version a database records, None when it is empty; SchemaError if foreign."""
    tables = set(inspect(engine).get_table_names())
    if not tables:
        return None
    if SchemaVersion.__tablename__ not in tables:
        raise SchemaError(
            f"the database holds tables ({', '.join(sorted(tables))}) but no schema_version "
            "table: it is not a gcs database; refusing to use it")
    with Session(engine) as session:
        versions = session.scalars(select(SchemaVersion.version)).all()
    if len(versions) != 1:
        raise SchemaError(f"schema_version holds {len(versions)} rows, expected 1; "
                          "refusing to use the database")
    return int(versions[0])


def check_database(url: str) -> int | None:
    """Read the stored schema version without changing the database; SchemaError if unusable."""
    if _is_sqlite_memory(url):
        return None
    # A bare engine without the pragma listener: switching a refused file to WAL would
    # already be a change to it.
    try:
        probe = create_engine(url)
    except (ArgumentError, ImportError) as exc:
        raise SchemaError(f"cannot use database URL {_safe_url(url)}: {exc}") from None
    try:
        version = stored_schema_version(probe)
    except SQLAlchemyError as exc:
        raise SchemaError(f"cannot open database {_safe_url(url)}: {exc.__class__.__name__}: "
                          f"{exc.args[0] if exc.args else ''}") from None
    finally:
        probe.dispose()
    if version is not None and version != SCHEMA_VERSION:
        newer = "a newer" if version > SCHEMA_VERSION else "an unknown"
        raise SchemaError(
            f"database {_safe_url(url)} has {newer} schema version {version}; this service "
            f"reads version {SCHEMA_VERSION}; refusing to touch it")
    return version


def open_database(url: str) -> Engine:
    """An engine on a usable database: a fresh one gets the tables, a foreign one is refused."""
    version = check_database(url)
    engine = _engine(url)
    try:
        if version is None and stored_schema_version(engine) is None:
            Base.metadata.create_all(engine)
            with Session(engine) as session, session.begin():
                session.add(SchemaVersion(id=1, version=SCHEMA_VERSION))
    except SQLAlchemyError as exc:
        engine.dispose()
        raise SchemaError(f"cannot create the tables in {_safe_url(url)}: {exc}") from None
    except SchemaError:
        engine.dispose()
        raise
    return engine


def fail_interrupted_plans(engine: Engine) -> list[int]:
    """Mark plans left queued or running (by a stopped service) as failed; returns their ids."""
    with Session(engine) as session, session.begin():
        plans = session.scalars(
            select(PlanRecord).where(PlanRecord.status.in_(("queued", "running")))).all()
        for plan in plans:
            plan.status = "failed"
            plan.error = STOPPED_WHILE_PLANNING
            plan.finished_at = utc_now()
        return [p.id for p in plans]
