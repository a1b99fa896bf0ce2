"""The distributed PSO coverage planner: agents per vehicle, run in one process or several."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from planner.agents import AgentSetup, Message, PlannerAgent, zone_raster
from planner.area import Area, AreaError, environmental_risk, initial_cell_values, sai_levels
from planner.bresenham import path_coverage
from planner.lattice import partition_cells, survey_lattice
from planner.plan import Plan, VehiclePlan
from planner.pso import PsoSettings
from planner.separation import stagger_starts
from planner.sortie import SortieSettings

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class PlannerSettings:
    """What a user may tune: swarm, sortie shape and objective weights."""

    sortie: SortieSettings = field(default_factory=SortieSettings)
    processes: bool = False

    @classmethod
    def build(cls, particles: int = 64, iterations: int = 100, variant: str = "mpso",
              waypoints: int = 8, processes: bool = False, **weights: float) -> PlannerSettings:
        """Settings from plain values, as the command line and the API take them."""
        if variant not in ("mpso", "pso"):
            raise AreaError(f"pso variant must be 'mpso' or 'pso', got {variant!r}")
        if not 2 <= particles <= 4096:
            raise AreaError(f"particles must be between 2 and 4096, got {particles}")
        if not 1 <= iterations <= 10_000:
            raise AreaError(f"iterations must be between 1 and 10000, got {iterations}")
        if not 1 <= waypoints <= 64:
            raise AreaError(f"waypoints must be between 1 and 64, got {waypoints}")
        factory = PsoSettings.mpso if variant == "mpso" else PsoSettings.conventional
        pso = factory(particles, iterations, patience=25)
        base = SortieSettings()
        w = replace(base.weights, **weights) if weights else base.weights
        return cls(SortieSettings(waypoints, base.leg_lanes, w, pso), processes)


def takeoff_pads_m(area: Area, vehicles: int) -> list[tuple[float, float]]:
    """Pads spread along x around the base station, 2 x min separation apart, inside the area."""
    bx, by = area.base_station_m
    spacing = max(2.0 * area.constraints.min_separation_m, 1.0)
    xs = bx + (np.arange(vehicles) - (vehicles - 1) / 2.0) * spacing
    shift = max(0.0, -xs.min()) - max(0.0, xs.max() - area.width_m)
    return [(float(x + shift), float(by)) for x in xs]


def cruise_altitudes_m(area: Area, vehicles: int) -> list[float]:
    """One altitude layer per vehicle above terrain + clearance, reused when they run out."""
    c = area.constraints
    floor = max(c.alt_min_m, area.terrain.max_height_m + c.terrain_clearance_m + 1.0)
    layers = max(1, int((c.alt_max_m - floor) // max(c.min_separation_m, 1.0)) + 1)
    step = max(c.min_separation_m, 1.0)
    return [float(min(floor + (k % layers) * step, c.alt_max_m)) for k in range(vehicles)]


def plan_pso(area: Area, vehicles: int, *, settings: PlannerSettings | None = None,
             seed: int = 0, progress: Progress | None = None) -> Plan:
    """Plan full coverage with one PSO agent per vehicle (the paper's Algorithm 3)."""
    if vehicles < 1:
        raise AreaError(f"vehicles must be at least 1, got {vehicles}")
    settings = settings or PlannerSettings()
    setups = agent_setups(area, vehicles, settings, seed)
    required = area.required_cells()
    total = max(int(required.sum()), 1)
    runner = _ProcessAgents(setups) if settings.processes else _InlineAgents(setups)
    try:
        covered = np.zeros(area.rows * area.cols, dtype=bool)
        rounds = 0
        while not runner.all_finished():
            rounds += 1
            for k in range(vehicles):
                for message in runner.step(k):
                    if hasattr(message, "cells"):
                        covered[message.cells] = True
                    runner.deliver(k, message)
                if progress:
                    progress(float(covered[required.ravel()].sum()) / total,
                             f"round {rounds}, {setups[k].vehicle_id}")
        tracks = runner.results()
    finally:
        runner.close()
    paths = [t["path"] for t in tracks]
    c = area.constraints
    starts = stagger_starts(paths, [0.0] * vehicles, c.speed_mps, c.min_separation_m)
    plans = [VehiclePlan(s.vehicle_id, starts[k], paths[k], tuple(tracks[k]["sortie_starts"]))
             for k, s in enumerate(setups)]
    history = {"vehicles": {s.vehicle_id: tracks[k]["history"] for k, s in enumerate(setups)},
               "evaluations": int(sum(t["evaluations"] for t in tracks))}
    plan = Plan(area, plans, "pso", seed, history=history)
    plan.metrics = plan_metrics(plan)
    if progress:
        progress(plan.metrics["coverage"], "done")
    return plan


def agent_setups(area: Area, vehicles: int, settings: PlannerSettings,
                 seed: int) -> list[AgentSetup]:
    """The shared initial map and each vehicle's share, pad, altitude and random stream."""
    rng = np.random.default_rng(seed)
    required = area.required_cells()
    values = initial_cell_values(sai_levels(area.rows, area.cols), rng) * required
    risk = environmental_risk(area.rows, area.cols, rng)
    owner = partition_cells(area, vehicles, required)
    lattice = survey_lattice(area)
    raster_m = min(area.cell_size_m / 10.0, 5.0)
    raster = zone_raster(area, raster_m)
    pads = takeoff_pads_m(area, vehicles)
    alts = cruise_altitudes_m(area, vehicles)
    seeds = np.random.SeedSequence(seed).spawn(vehicles)
    return [AgentSetup(f"uav{k + 1}", k, area, lattice, owner, values, risk, raster, raster_m,
                       pads[k], alts[k], 0.0, int(seeds[k].generate_state(1)[0]),
                       settings.sortie) for k in range(vehicles)]


def plan_metrics(plan: Plan) -> dict[str, object]:
    """Coverage, lengths and makespan as the planner itself measures them."""
    a = plan.area
    c = a.constraints
    covered = np.zeros((a.rows, a.cols), dtype=bool)
    for v in plan.vehicles:
        covered |= path_coverage(v.path_m, a.rows, a.cols, a.cell_size_m, c.sensor_radius_m)
    required = a.required_cells()
    return {
        "coverage": float((covered & required).sum() / max(required.sum(), 1)),
        "length_m": {v.id: round(v.length_m(), 3) for v in plan.vehicles},
        "length_2d_m": {v.id: round(v.length_2d_m(), 3) for v in plan.vehicles},
        "makespan_s": round(plan.makespan_s(), 3),
    }


def _agent_result(agent: PlannerAgent) -> dict[str, object]:
    return {"path": agent.vehicle_track(), "sortie_starts": agent.sortie_starts,
            "history": agent.history, "evaluations": agent.evaluations}


class _InlineAgents:
    """All agents in this process; messages are handed over as values."""

    def __init__(self, setups: list[AgentSetup]) -> None:
        self.agents = [PlannerAgent(s) for s in setups]

    def step(self, k: int) -> list[Message]:
        return self.agents[k].step()

    def deliver(self, sender: int, message: Message) -> None:
        for j, agent in enumerate(self.agents):
            if j != sender:
                agent.receive(message)

    def all_finished(self) -> bool:
        return all(a.finished for a in self.agents)

    def results(self) -> list[dict[str, object]]:
        return [_agent_result(a) for a in self.agents]

    def close(self) -> None:
        pass


def _agent_process(setup: AgentSetup, conn: mp.connection.Connection) -> None:
    agent = PlannerAgent(setup)
    while True:
        kind, payload = conn.recv()
        if kind == "step":
            conn.send((agent.step(), agent.finished))
        elif kind == "receive":
            agent.receive(payload)
        elif kind == "result":
            conn.send(_agent_result(agent))
        else:
            conn.close()
            return


class _ProcessAgents:
    """Each agent in its own process; the coordinator only relays their messages, like a radio."""

    def __init__(self, setups: list[AgentSetup]) -> None:
        ctx = mp.get_context("spawn")
        self.conns = []
        self.procs = []
        self.finished = [False] * len(setups)
        for s in setups:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_agent_process, args=(s, child), daemon=True)
            proc.start()
            self.conns.append(parent)
            self.procs.append(proc)

    def step(self, k: int) -> list[Message]:
        if self.finished[k]:
            return []
        self.conns[k].send(("step", None))
        messages, self.finished[k] = self.conns[k].recv()
        return messages

    def deliver(self, sender: int, message: Message) -> None:
        for j, conn in enumerate(self.conns):
            if j != sender:
                conn.send(("receive", message))

    def all_finished(self) -> bool:
        return all(self.finished)

    def results(self) -> list[dict[str, object]]:
        out = []
        for conn in self.conns:
            conn.send(("result", None))
            out.append(conn.recv())
        return out

    def close(self) -> None:
        for conn, proc in zip(self.conns, self.procs, strict=True):
            try:
                conn.send(("stop", None))
            except (OSError, BrokenPipeError):
                pass
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
