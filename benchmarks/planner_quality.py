"""Mission quality of the PSO planner against the lawnmower baseline, seeds 1-5.

Prints, per scenario and seed: coverage, violations, makespan, the makespan ratio PSO /
lawnmower, the ratio of each to the lower bound free area / (2 r) / N / v, and the
importance-weighted mean time to first coverage of both.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.lawnmower import plan_lawnmower
from planner.pso_planner import plan_pso
from planner.scenarios import scenario
from planner.verify import verify_plan


def lower_bound_s(name: str) -> float:
    """Free area over twice the sensor radius, shared by the fleet, at cruise speed."""
    s = scenario(name)
    a = s.area
    free_m2 = a.required_cells().sum() * a.cell_size_m ** 2
    c = a.constraints
    return free_m2 / (2 * c.sensor_radius_m) / s.vehicles / c.speed_mps


def main() -> None:
    """Run the comparison and print one row per scenario and seed."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", nargs="+", default=["paper-20x20", "paper-30x30"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    args = ap.parse_args()
    print(f"{'scenario':<12} {'seed':>4} {'planner':<9} {'cov %':>6} {'viol':>4} "
          f"{'makespan s':>10} {'/bound':>6} {'wmean 1st s':>11} {'plan s':>7}")
    for name in args.scenarios:
        s = scenario(name)
        bound = lower_bound_s(name)
        t0 = time.perf_counter()
        lawn = verify_plan(plan_lawnmower(s.area, s.vehicles).to_json())
        lawn_s = time.perf_counter() - t0
        ratios, wratios = [], []
        for seed in args.seeds:
            t0 = time.perf_counter()
            pso_plan = plan_pso(s.area, s.vehicles, seed=seed)
            pso_s = time.perf_counter() - t0
            pso = verify_plan(pso_plan.to_json())
            for label, r, secs in (("pso", pso, pso_s), ("lawnmower", lawn, lawn_s)):
                print(f"{name:<12} {seed:>4} {label:<9} {100 * r.coverage:6.1f} "
                      f"{len(r.violations):>4} {r.makespan_s:10.1f} {r.makespan_s / bound:6.2f} "
                      f"{r.weighted_mean_first_coverage_s:11.1f} {secs:7.2f}")
            ratios.append(pso.makespan_s / lawn.makespan_s)
            wratios.append(pso.weighted_mean_first_coverage_s / lawn.weighted_mean_first_coverage_s)
        print(f"{name}: makespan PSO/lawnmower mean {np.mean(ratios):.3f} max {np.max(ratios):.3f};"
              f" weighted first-coverage PSO/lawnmower mean {np.mean(wratios):.3f} "
              f"max {np.max(wratios):.3f}; lower bound {bound:.1f} s")


if __name__ == "__main__":
    main()
