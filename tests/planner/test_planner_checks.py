"""Properties every planner must have, checked by the independent verifier on each scenario."""

from __future__ import annotations

import numpy as np
import pytest

from planner.lawnmower import plan_lawnmower
from planner.pso import PsoSettings
from planner.pso_planner import PlannerSettings, plan_pso
from planner.scenarios import scenario
from planner.verify import verify_plan

FAST = PlannerSettings.build(particles=32, iterations=40)


def _plan(planner: str, name: str, seed: int = 1):
    s = scenario(name)
    if planner == "lawnmower":
        return plan_lawnmower(s.area, s.vehicles)
    return plan_pso(s.area, s.vehicles, settings=FAST, seed=seed)


@pytest.mark.parametrize("planner", ["pso", "lawnmower"])
@pytest.mark.parametrize("name", ["paper-20x20", "paper-30x30"])
def test_plan_is_verified_complete_and_legal(planner: str, name: str) -> None:
    plan = _plan(planner, name)
    report = verify_plan(plan.to_json())
    assert report.coverage == pytest.approx(1.0)
    assert report.violations == ()
    assert report.ok
    assert len(report.vehicles) == scenario(name).vehicles
    # Every vehicle starts and ends above its own pad at the base station's edge.
    for v in plan.vehicles:
        assert v.path_m[0][:2] == pytest.approx(v.path_m[-1][:2])
        assert abs(v.path_m[0][1] - plan.area.base_station_m[1]) < 1e-9


def test_pso_surveys_edges_before_lawnmower_does() -> None:
    pso = verify_plan(_plan("pso", "paper-20x20").to_json())
    lawn = verify_plan(_plan("lawnmower", "paper-20x20").to_json())
    assert pso.weighted_mean_first_coverage_s < 0.9 * lawn.weighted_mean_first_coverage_s


def test_pso_plan_is_deterministic_for_a_seed() -> None:
    a = _plan("pso", "paper-20x20", seed=3)
    b = _plan("pso", "paper-20x20", seed=3)
    for va, vb in zip(a.vehicles, b.vehicles, strict=True):
        np.testing.assert_array_equal(va.path_m, vb.path_m)


def test_agents_in_separate_processes_plan_the_same_as_in_one() -> None:
    s = scenario("paper-20x20")
    inline = plan_pso(s.area, s.vehicles, settings=FAST, seed=2)
    settings = PlannerSettings(FAST.sortie, processes=True)
    spread = plan_pso(s.area, s.vehicles, settings=settings, seed=2)
    for va, vb in zip(inline.vehicles, spread.vehicles, strict=True):
        np.testing.assert_allclose(va.path_m, vb.path_m)
        assert va.start_time_s == vb.start_time_s


def test_history_has_one_value_per_iteration_and_never_worsens() -> None:
    plan = _plan("pso", "paper-20x20")
    sorties = plan.history["vehicles"]["uav1"]
    assert sorties, "every vehicle plans at least one sortie"
    for sortie in sorties:
        fitness = np.asarray(sortie["fitness"])
        assert 2 <= len(fitness) <= FAST.sortie.pso.iterations + 1
        assert np.all(np.diff(fitness) >= 0)
        assert len(sortie["ec"]) == len(sortie["sai"]) == len(fitness)


def test_sortie_pso_beats_random_candidates() -> None:
    """The swarm's first sortie is at least as fit as the best of 200 random candidates."""
    from planner.agents import PlannerAgent
    from planner.pso_planner import agent_setups
    from planner.sortie import solve_sortie

    s = scenario("paper-20x20")
    setup = agent_setups(s.area, s.vehicles, FAST, seed=1)[0]
    agent = PlannerAgent(setup)
    problem = agent.sortie_problem(agent.remaining_node_gain(), snap=True)
    rng = np.random.default_rng(7)
    span = problem.upper - problem.lower
    random_positions = problem.lower + rng.random((200, problem.lower.size)) * span
    best_random = float(problem.fitness(random_positions).max())
    result = solve_sortie(problem, [], np.random.default_rng(1))
    assert result.terms["fitness"] >= best_random
    assert result.terms["sai"] > 0


def test_conventional_variant_is_selectable() -> None:
    settings = PlannerSettings.build(particles=16, iterations=10, variant="pso")
    assert settings.sortie.pso == PsoSettings.conventional(16, 10, patience=25)
