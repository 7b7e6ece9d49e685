import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.propose.cmaes import cmaes_maximise
from coadapt_lab.propose.pso import PSOSettings, pso_maximise

LOW, HIGH = np.full(9, -5.12), np.full(9, 5.12)
SHIFT = np.linspace(-2.0, 2.5, 9)


def shifted_sphere(x):
    return -np.sum((x - SHIFT) ** 2, axis=1)


def shifted_rastrigin(x):
    z = x - SHIFT
    return -(10 * z.shape[1] + np.sum(z**2 - 10 * np.cos(2 * np.pi * z), axis=1))


def test_pso_finds_the_optimum_of_a_shifted_sphere():
    result = pso_maximise(shifted_sphere, LOW, HIGH, PSOSettings(200, 200), np.random.default_rng(0))
    assert np.max(np.abs(result.best - SHIFT)) < 1e-2
    assert result.history == sorted(result.history)  # the swarm's best never gets worse


def test_pso_finds_the_global_basin_of_a_shifted_rastrigin():
    result = pso_maximise(shifted_rastrigin, LOW, HIGH, PSOSettings(700, 250), np.random.default_rng(0))
    assert -result.best_value < 3.0  # a value below 3 is only reached near the global optimum
    assert np.max(np.abs(result.best - SHIFT)) < 1.1


@given(st.integers(0, 2**31), st.integers(2, 9))
@settings(max_examples=20, deadline=None)
def test_pso_only_ever_evaluates_points_within_the_bounds(seed, dim):
    rng = np.random.default_rng(seed)
    low = rng.uniform(-3, 0, dim)
    high = low + rng.uniform(0.01, 3, dim)
    seen = []

    def objective(x):
        seen.append(x.copy())
        return rng.normal(size=len(x))  # a rugged objective pushes particles to the walls

    result = pso_maximise(objective, low, high, PSOSettings(30, 15), np.random.default_rng(seed))
    points = np.concatenate(seen)
    assert np.all(points >= low) and np.all(points <= high)
    assert np.all(result.best >= low) and np.all(result.best <= high)


def test_pso_is_deterministic_for_a_seed():
    a = pso_maximise(shifted_rastrigin, LOW, HIGH, PSOSettings(50, 20), np.random.default_rng(3))
    b = pso_maximise(shifted_rastrigin, LOW, HIGH, PSOSettings(50, 20), np.random.default_rng(3))
    assert np.array_equal(a.best, b.best) and a.history == b.history


# CMA-ES converges less tightly against the edge of the feasible region than the swarm
@pytest.mark.parametrize("maximise, tolerance", [(pso_maximise, 0.3), (cmaes_maximise, 0.8)])
def test_with_a_feasibility_check_the_best_is_the_best_feasible_design_and_only_leaders_are_checked(
    maximise, tolerance
):
    # the sphere's optimum (SHIFT, whose last coordinate is 2.5) lies outside x8 <= 1
    checked = []

    def feasible(x):
        checked.append(x.copy())
        return bool(x[8] <= 1.0)

    result = maximise(
        shifted_sphere, LOW, HIGH, PSOSettings(100, 150), np.random.default_rng(1), None, feasible
    )
    assert result.best[8] <= 1.0
    assert any(np.array_equal(result.best, c) for c in checked), "the best was never checked"
    expected = np.where(np.arange(9) == 8, 1.0, SHIFT)  # SHIFT projected onto the feasible side
    assert np.max(np.abs(result.best - expected)) < tolerance
    assert len(checked) < 100 * 150 / 3  # the check ran for would-be leaders, not every particle
