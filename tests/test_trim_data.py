"""The shipped trim cycles must be what the solvers produce today (no silent staleness)."""

import numpy as np
import pytest

from flapenv.trim import GRID_STEPS, TrimCycle, load_trim, solve_trim


@pytest.mark.parametrize("name", ["hawkmoth", "bird"])
def test_shipped_cycle_matches_a_fresh_solve(name):
    shipped = load_trim(name)
    fresh = solve_trim(name)
    assert shipped.n_nodes == fresh.n_nodes == GRID_STEPS[name]
    assert shipped.period == pytest.approx(fresh.period, rel=1e-14)
    scale = np.max(np.abs(fresh.x), axis=0) + 1e-12
    assert np.max(np.abs(shipped.x - fresh.x) / scale) < 1e-6
    np.testing.assert_allclose(np.sort_complex(shipped.multipliers), np.sort_complex(fresh.multipliers), atol=1e-6)
    for k, v in fresh.inputs.items():
        assert shipped.inputs[k] == pytest.approx(v, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("name", ["hawkmoth", "bird"])
def test_shipped_cycle_is_periodic_and_floquet_consistent(name):
    tc = load_trim(name)
    assert np.max(np.abs(tc.x[-1] - tc.x[0]) / (np.abs(tc.x).max(axis=0) + 1e-12)) < 1e-8
    mu = np.linalg.eigvals(tc.stm[-1])
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(tc.multipliers), atol=1e-10)
    # the periodic Floquet basis is T-periodic: P(T) = P(0)
    P = tc.floquet_basis()
    np.testing.assert_allclose(P[-1], P[0], atol=1e-8 * np.abs(P[0]).max())


def test_round_trip(tmp_path):
    tc = load_trim("bird")
    back = TrimCycle.load(tc.save(tmp_path / "x.npz"))
    np.testing.assert_array_equal(back.x, tc.x)
    assert back.inputs == tc.inputs and back.meta == tc.meta
