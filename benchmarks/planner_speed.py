"""Planning time per scenario and PSO swarm-evaluation throughput against two baselines.

Throughput is particle-waypoints scored per second on the same sortie fitness: our
vectorised swarm evaluation, a plain per-particle Python loop over it, and pyswarms'
GlobalBestPSO driving the same objective. All three run in this process, in this run.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from planner.agents import PlannerAgent
from planner.pso_planner import PlannerSettings, agent_setups, plan_pso
from planner.scenarios import scenario
from planner.sortie import SortieProblem


def first_sortie_problem() -> SortieProblem:
    """The first sortie of uav1 on paper-20x20, as its agent would pose it."""
    s = scenario("paper-20x20")
    setup = agent_setups(s.area, s.vehicles, PlannerSettings(), seed=1)[0]
    agent = PlannerAgent(setup)
    remaining = agent.own & (agent.values > 0)
    return SortieProblem(
        area=s.area, lattice=setup.lattice, settings=setup.settings,
        start_m=np.array([*setup.pad_m, setup.altitude_m]), start_time_s=0.0, heading_in=None,
        cell_values=np.where(agent.own, agent.values, 0.0), cell_risk=setup.cell_risk,
        outside_range=agent.outside_range, zone_raster=setup.zone_raster,
        zone_raster_m=setup.zone_raster_m, others=[], altitude_m=setup.altitude_m, snap=True,
        node_value=agent._node_gain(remaining))


def throughput(problem: SortieProblem, particles: int = 64, rounds: int = 50) -> dict[str, float]:
    """Particle-waypoints per second for the three ways of scoring a swarm."""
    rng = np.random.default_rng(0)
    span = problem.upper - problem.lower
    swarm = problem.lower + rng.random((particles, span.size)) * span
    n_wp = problem.settings.waypoints
    t0 = time.perf_counter()
    for _ in range(rounds):
        problem.fitness(swarm)
    vectorised = particles * n_wp * rounds / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(max(1, rounds // 10)):
        for p in swarm:
            problem.fitness(p[None, :])
    loop = particles * n_wp * max(1, rounds // 10) / (time.perf_counter() - t0)
    out = {"vectorised": vectorised, "per_particle_loop": loop}
    try:
        import pyswarms as ps
    except ImportError:
        return out
    bounds = (problem.lower, problem.upper)
    opt = ps.single.GlobalBestPSO(n_particles=particles, dimensions=span.size,
                                  options={"c1": 2.0, "c2": 2.0, "w": 0.8}, bounds=bounds)
    t0 = time.perf_counter()
    opt.optimize(lambda x: -problem.fitness(x), iters=rounds, verbose=False)
    out["pyswarms_globalbest"] = particles * n_wp * rounds / (time.perf_counter() - t0)
    return out


def main() -> None:
    """Print planning times and throughput ratios."""
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    for name in ("paper-20x20", "paper-30x30", "large"):
        s = scenario(name)
        t0 = time.perf_counter()
        plan = plan_pso(s.area, s.vehicles, seed=1)
        elapsed = time.perf_counter() - t0
        print(f"plan {name:<12} {s.vehicles:>2} UAVs: {elapsed:6.2f} s, coverage "
              f"{100 * plan.metrics['coverage']:.1f} %, makespan {plan.metrics['makespan_s']:.0f} s")
    rates = throughput(first_sortie_problem())
    base = rates["vectorised"]
    for k, v in rates.items():
        print(f"throughput {k:<22} {v:12.0f} particle-waypoints/s  (vectorised / this = "
              f"{base / v:6.1f}x)")


if __name__ == "__main__":
    main()
