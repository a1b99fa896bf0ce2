"""Planning jobs: the worker-process function and the runner that feeds results to storage.

Planning runs in a process pool so the service's event loop and threads stay free. A worker
reports progress through a queue served by a multiprocessing Manager; a pump thread in the
service drains it into the plan rows, which the routes and the event stream read.
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import queue
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from sqlalchemy import Engine, case, update
from sqlalchemy.orm import Session

from api.db import STOPPED_WHILE_PLANNING, PlanRecord, utc_now

log = logging.getLogger(__name__)

# A worker only reports progress that moved by at least this much (and always "done"),
# so a long plan does not flood the queue and the database with rows of noise.
PROGRESS_STEP = 0.01
# How long the pump waits on an empty queue before checking whether it should stop.
PUMP_POLL_S = 0.2


def run_plan_job(plan_id: int, area_document: dict[str, Any], params: dict[str, Any],
                 progress_queue: Any) -> dict[str, Any]:
    """Plan and verify one job in a worker process; returns plain data for storage."""
    from planner.area_doc import area_from_doc
    from planner.lawnmower import plan_lawnmower
    from planner.pso_planner import PlannerSettings, plan_pso
    from planner.verify import verify_plan

    progress_queue.put((plan_id, "running", 0.0, "started"))
    area, _ = area_from_doc(area_document)
    vehicles = int(params["vehicle_count"])
    if params["planner"] == "lawnmower":
        plan = plan_lawnmower(area, vehicles)
    else:
        last = [-1.0]

        def report(fraction: float, label: str) -> None:
            if fraction - last[0] >= PROGRESS_STEP or label == "done":
                last[0] = fraction
                progress_queue.put((plan_id, "running", min(max(fraction, 0.0), 1.0), label))

        settings = PlannerSettings.build(params["particles"], params["iterations"],
                                         params["variant"], params["waypoints"], False,
                                         **params.get("weights", {}))
        plan = plan_pso(area, vehicles, settings=settings, seed=params["seed"], progress=report)
    doc = plan.to_json()
    verification = verify_plan(doc).to_dict()
    return {"plan_json": json.dumps(doc), "verification": verification,
            "history": plan.history or None}


class JobRunner:
    """Submits plan jobs to a process pool and records their progress and results."""

    def __init__(self, engine: Engine, workers: int) -> None:
        self.engine = engine
        ctx = mp.get_context("spawn")
        # Spawned, not forked: the service has threads (uvicorn, the pump) a fork would copy
        # mid-flight.
        self._manager = ctx.Manager()
        self._queue = self._manager.Queue()
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        self._futures: dict[int, Future[dict[str, Any]]] = {}
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._pump = threading.Thread(target=self._drain, name="plan-progress", daemon=True)
        self._pump.start()

    def submit(self, plan_id: int, area_document: dict[str, Any], params: dict[str, Any]) -> None:
        """Queue a stored plan for planning."""
        future = self._pool.submit(run_plan_job, plan_id, area_document, params, self._queue)
        with self._lock:
            self._futures[plan_id] = future
        future.add_done_callback(lambda f: self._finished(plan_id, f))

    def active(self) -> int:
        """Plans submitted and not yet finished."""
        with self._lock:
            return len(self._futures)

    def forget(self, plan_id: int) -> None:
        """Drop a deleted plan: cancel it if it has not started, ignore its result otherwise."""
        with self._lock:
            future = self._futures.pop(plan_id, None)
        if future is not None:
            future.cancel()

    def _finished(self, plan_id: int, future: Future[dict[str, Any]]) -> None:
        with self._lock:
            if self._futures.pop(plan_id, None) is None:
                return
        if self._closed.is_set() or future.cancelled():
            return
        try:
            self._store_result(plan_id, future)
        except Exception:
            log.exception("could not store the result of plan %s", plan_id)

    def _store_result(self, plan_id: int, future: Future[dict[str, Any]]) -> None:
        exc = future.exception()
        with Session(self.engine) as session, session.begin():
            plan = session.get(PlanRecord, plan_id)
            if plan is None:
                return
            plan.finished_at = utc_now()
            if exc is None:
                result = future.result()
                plan.status = "done"
                plan.progress = 1.0
                plan.progress_label = "done"
                plan.plan_json = result["plan_json"]
                plan.verification = result["verification"]
                plan.history = result["history"]
            else:
                plan.status = "failed"
                plan.error = _describe(exc)
                log.warning("plan %s failed: %s", plan_id, plan.error)

    def _drain(self) -> None:
        while not self._closed.is_set():
            try:
                plan_id, status, fraction, label = self._queue.get(timeout=PUMP_POLL_S)
            except queue.Empty:
                continue
            except (EOFError, OSError, BrokenPipeError):
                return
            try:
                self._store_progress(plan_id, fraction, label)
            except Exception:
                log.exception("could not record the progress of plan %s", plan_id)

    def _store_progress(self, plan_id: int, fraction: float, label: str) -> None:
        # Conditional updates, not read-modify-write: the result of a plan may be stored by
        # another thread between a read and a write here, and a late progress report must
        # never move a finished plan back to running.
        unfinished = PlanRecord.status.in_(("queued", "running"))
        with Session(self.engine) as session, session.begin():
            session.execute(update(PlanRecord)
                            .where(PlanRecord.id == plan_id, PlanRecord.status == "queued")
                            .values(status="running", started_at=utc_now()))
            session.execute(update(PlanRecord)
                            .where(PlanRecord.id == plan_id, unfinished)
                            .values(progress=case((PlanRecord.progress < float(fraction),
                                                   float(fraction)),
                                                  else_=PlanRecord.progress),
                                    progress_label=label[:200]))

    def close(self) -> list[int]:
        """Stop: in-flight plans are marked failed, workers are stopped; returns their ids."""
        self._closed.set()
        with self._lock:
            pending = list(self._futures)
            self._futures.clear()
        # ProcessPoolExecutor has no public way to stop a busy worker before Python 3.14;
        # a running plan could take minutes and its result would be thrown away anyway.
        workers = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        if pending:
            for process in workers:
                process.terminate()
        self._pump.join(timeout=5)
        self._manager.shutdown()
        if pending:
            with Session(self.engine) as session, session.begin():
                for plan_id in pending:
                    plan = session.get(PlanRecord, plan_id)
                    if plan is not None and plan.status in ("queued", "running"):
                        plan.status = "failed"
                        plan.error = STOPPED_WHILE_PLANNING
                        plan.finished_at = utc_now()
        return pending


def _describe(exc: BaseException) -> str:
    from planner.area import AreaError

    if isinstance(exc, AreaError):
        return str(exc)
    name = exc.__class__.__name__
    if name == "BrokenProcessPool":
        return "the planning worker stopped unexpectedly"
    return f"planner error: {name}: {exc}"
