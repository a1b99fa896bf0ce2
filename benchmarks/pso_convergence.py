"""The paper's Figure 3 on our fitness: mPSO against conventional PSO, and swarm size.

Runs uav1's first paper-20x20 sortie from a random swarm (no greedy seeds, so only the
optimiser is measured), seeds 1-5, and prints the mean best fitness after 100 iterations
for each variant and particle count; writes out/bench/pso_convergence.png.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from planner_speed import first_sortie_problem

from planner.pso import PsoSettings, optimise


def main() -> None:
    """Print the final fitness table and write the convergence figure."""
    problem = first_sortie_problem()
    fig = Figure(figsize=(11, 4))
    FigureCanvasAgg(fig)
    ax_variant, ax_size = fig.subplots(1, 2)
    print(f"{'variant':<13} {'particles':>9} {'mean best fitness':>18} {'min':>8} {'max':>8}")
    variants = (("mPSO", PsoSettings.mpso), ("conventional", PsoSettings.conventional))
    for variant, factory in variants:
        for particles in (32, 64, 128, 150, 256, 512):
            finals, curves = [], []
            for seed in range(1, 6):
                r = optimise(problem.fitness, problem.lower, problem.upper,
                             factory(particles, 100), np.random.default_rng(seed))
                finals.append(r.best_fitness)
                curves.append(r.history)
            print(f"{variant:<13} {particles:>9} {np.mean(finals):18.4f} {np.min(finals):8.4f} "
                  f"{np.max(finals):8.4f}")
            mean_curve = np.mean(curves, axis=0)
            if particles == 150:
                ax_variant.plot(mean_curve, label=variant)
            if variant == "mPSO":
                ax_size.plot(mean_curve, label=f"{particles} particles")
    for ax, title in ((ax_variant, "(a) mPSO vs conventional PSO, 150 particles"),
                      (ax_size, "(b) mPSO, number of particles")):
        ax.set_title(title)
        ax.set_xlabel("iteration")
        ax.set_ylabel("best dynamic fitness (mean of 5 seeds)")
        ax.grid(alpha=0.3)
        ax.legend()
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "pso_convergence.png", dpi=100)
    print(f"wrote {out / 'pso_convergence.png'}")


if __name__ == "__main__":
    main()
