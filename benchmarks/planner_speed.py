"""Planning time per scenario and PSO swarm-evaluation throughput against two baselines.

Throughput is particle-waypoints scored per second by a whole PSO run on the same sortie
fitness (uav1's first sortie on paper-20x20): our optimiser with the vectorised swarm
objective, the same with the objective called per particle in a Python loop, and pyswarms'
GlobalBestPSO. All three run in this process, in this run.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from planner.agents import PlannerAgent
from planner.pso import PsoSettings, optimise
from planner.pso_planner import PlannerSettings, agent_setups, plan_pso
from planner.scenarios import scenario
from planner.sortie import SortieProblem


def first_sortie_problem() -> SortieProblem:
    """The first sortie of uav1 on paper-20x20, as its agent would pose it."""
    s = scenario("paper-20x20")
    setup = agent_setups(s.area, s.vehicles, PlannerSettings(), seed=1)[0]
    agent = PlannerAgent(setup)
    return agent.sortie_problem(agent.remaining_node_gain(), snap=True)


def throughput(problem: SortieProblem, particles: int = 64,
               iterations: int = 50) -> dict[str, float]:
    """Particle-waypoints scored per second by three whole PSO runs on the same fitness.

    Ours with the vectorised swarm objective, ours with the objective called particle by
    particle (a plain Python loop), and pyswarms' GlobalBestPSO with the same coefficients.
    """
    settings = PsoSettings.mpso(particles, iterations)
    work = particles * problem.settings.waypoints * (iterations + 1)
    t0 = time.perf_counter()
    optimise(problem.fitness, problem.lower, problem.upper, settings, np.random.default_rng(0))
    out = {"ours_vectorised": work / (time.perf_counter() - t0)}

    def one_by_one(positions: np.ndarray) -> np.ndarray:
        return np.array([problem.fitness(p[None, :])[0] for p in positions])

    loop_iterations = max(1, iterations // 10)
    loop_work = particles * problem.settings.waypoints * (loop_iterations + 1)
    t0 = time.perf_counter()
    optimise(one_by_one, problem.lower, problem.upper,
             PsoSettings.mpso(particles, loop_iterations), np.random.default_rng(0))
    out["per_particle_loop"] = loop_work / (time.perf_counter() - t0)
    try:
        import pyswarms as ps
    except ImportError:
        return out
    opt = ps.single.GlobalBestPSO(n_particles=particles, dimensions=problem.lower.size,
                                  options={"c1": 2.0, "c2": 2.0, "w": 0.8},
                                  bounds=(problem.lower, problem.upper))
    t0 = time.perf_counter()
    opt.optimize(lambda x: -problem.fitness(x), iters=iterations + 1, verbose=False)
    out["pyswarms_globalbest"] = work / (time.perf_counter() - t0)
    return out


def main() -> None:
    """Print planning times and throughput ratios."""
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    for name in ("paper-20x20", "paper-30x30", "large"):
        s = scenario(name)
        t0 = time.perf_counter()
        c0 = time.process_time()
        plan = plan_pso(s.area, s.vehicles, seed=1)
        elapsed = time.perf_counter() - t0
        cpu = time.process_time() - c0
        print(f"plan {name:<12} {s.vehicles:>2} UAVs: {elapsed:6.2f} s wall, {cpu:6.2f} s CPU, "
              f"coverage {100 * plan.metrics['coverage']:.1f} %, "
              f"makespan {plan.metrics['makespan_s']:.0f} s")
    rates = throughput(first_sortie_problem())
    base = rates["ours_vectorised"]
    for k, v in rates.items():
        print(f"throughput {k:<22} {v:12.0f} particle-waypoints/s  (vectorised / this = "
              f"{base / v:6.1f}x)")


if __name__ == "__main__":
    main()
