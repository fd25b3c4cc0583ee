"""Appendix A fitness: each component at its boundaries against hand-computed values."""

import math

import numpy as np
import pytest

from esm.angles import wrap_up as wrap
from esm.fitness.appendix_a import (
    DEFAULT_LIMITS,
    accumulate,
    components,
    components_np,
    f_cycle,
    f_cycle_np,
    fitness_table,
    score,
    score_np,
    score_scaled,
)

D = math.pi / 180.0
TABLE = fitness_table(DEFAULT_LIMITS)
ZERO = dict(err_n=0.0, err_e=0.0, err_h=0.0, err_yaw=0.0, err_roll=0.0, err_pitch=0.0,
            vn=0.0, ve=0.0, vv=0.0, p=0.0, q=0.0, n_saturated=0.0)


def cycle(**kw):
    args = {**ZERO, **kw}
    return f_cycle(*args.values(), TABLE)


@pytest.mark.parametrize(("e", "expected"), [
    (0.0, 1.0),            # perfect
    (0.035, 0.625),        # half the core: 3*(0.035)/(4*0.07) + 0.25
    (0.07, 0.25),          # core boundary (continuous from both sides)
    (0.135, 0.125),        # midway between core and range: 0.065 / (4*0.13)
    (0.2, 0.0),            # range boundary
    (0.5, 0.0),            # beyond the range: clipped at 0
])
def test_piecewise_score_matches_hand_values(e, expected):
    assert score(e, 0.2, 0.07) == pytest.approx(expected, abs=1e-12)
    k_out, k_in = 1 / (4 * (0.2 - 0.07)), 3 / (4 * 0.07)
    assert score_scaled(e, 0.2, 0.07, k_out, k_in) == pytest.approx(expected, abs=1e-12)
    assert float(score_np(np.array(e), 0.2, 0.07)) == pytest.approx(expected, abs=1e-12)


def test_score_is_continuous_at_the_core_boundary():
    lc = 0.07
    assert score(lc - 1e-12, 0.2, lc) == pytest.approx(score(lc + 1e-12, 0.2, lc), abs=1e-9)


def test_perfect_cycle_scores_ten():
    assert cycle() == pytest.approx(10.0)


@pytest.mark.parametrize(("kw", "loss"), [
    ({"err_n": 0.042, "err_e": 0.056}, 0.75),               # |e|=0.07 = l_pc -> f_p = 0.25
    ({"err_n": 0.2}, 1.0),                                   # l_p -> 0
    ({"err_h": -0.03}, 0.75),                                # l_hc
    ({"err_h": 0.115}, 0.875),                               # midway h: 0.085/(4*0.17)=0.125
    ({"err_yaw": 10 * D}, 0.75),                             # l_psic
    ({"err_yaw": 2 * math.pi - 10 * D}, 0.75),               # wrapped to -10 deg
    ({"err_yaw": 2 * math.pi}, 0.0),                         # wraps to 0
    ({"err_yaw": 30 * D}, 1.0),                              # l_psi
    ({"err_roll": 3 * D}, 0.75),                             # one attitude term at l_ac
    ({"err_roll": 15 * D, "err_pitch": -15 * D}, 2.0),       # both attitude terms at l_a
    ({"vn": 0.12, "ve": 0.16}, 0.75),                        # |v_h| = 0.2 = l_vhc
    ({"vv": -0.1}, 0.75),                                    # l_vvc
    ({"vv": 1.0}, 1.0),                                      # l_vv
    ({"p": 30 * D}, 0.75),                                   # l_omegac
    ({"p": 250 * D, "q": -250 * D}, 2.0),                    # both rate terms at l_omega
    ({"n_saturated": 1.0}, 0.25),                            # f_l = 3/4
    ({"n_saturated": 4.0}, 1.0),                             # f_l = 0
])
def test_each_component_at_its_boundary(kw, loss):
    assert cycle(**kw) == pytest.approx(10.0 - loss, abs=1e-9)


def test_numpy_twin_matches_the_numba_scalar():
    rng = np.random.default_rng(3)
    n = 200
    args = [rng.normal(0, s, n) for s in (0.1, 0.1, 0.1, 1.0, 0.2, 0.2, 0.5, 0.5, 0.3, 2.0, 2.0)]
    args.append(rng.integers(0, 5, n).astype(float))
    vec = f_cycle_np(*args)
    scal = np.array([f_cycle(*(a[i] for a in args), TABLE) for i in range(n)])
    np.testing.assert_allclose(vec, scal, rtol=0, atol=1e-12)
    parts = components_np(*args)
    assert set(parts) == {"f_p", "f_h", "f_psi", "f_a", "f_vh", "f_vv", "f_omega", "f_l"}
    assert np.all((vec >= 0) & (vec <= 10))


def test_wrap_is_atan2_of_sin_cos():
    # the same angle as atan2(sin, cos), in (-pi, pi]; at exactly -pi atan2 returns -pi (the
    # float sin(-pi) is -1.2e-16), wrap the equivalent +pi
    for a in (-7.0, -math.pi, 0.3, math.pi, 10.0, -3 * math.pi, 1e3):
        w, ref = wrap(a), math.atan2(math.sin(a), math.cos(a))
        assert -math.pi < w <= math.pi
        assert math.cos(w) == pytest.approx(math.cos(ref), abs=1e-12)
        assert math.sin(w) == pytest.approx(math.sin(ref), abs=1e-12)
        if abs(abs(ref) - math.pi) > 1e-9:
            assert w == pytest.approx(ref, abs=1e-12)


def test_the_fitness_table_holds_the_limits_and_the_slopes_of_each_pair():
    table = fitness_table(DEFAULT_LIMITS)
    assert table.shape == (2, len(DEFAULT_LIMITS))
    np.testing.assert_array_equal(table[0], DEFAULT_LIMITS)
    for j in range(0, len(DEFAULT_LIMITS), 2):
        lim, core = DEFAULT_LIMITS[j], DEFAULT_LIMITS[j + 1]
        for e in np.linspace(0.0, 1.5 * lim, 301):
            assert score_scaled(e, lim, core, table[1, j], table[1, j + 1]) == pytest.approx(
                score(e, lim, core), abs=1e-15)


def test_accumulate_adds_the_components_and_sums_as_numpy() -> None:
    # the MAVLink rig's one call per scored tick: parts += components(...), return parts.sum()
    table = TABLE
    rng = np.random.default_rng(7)
    parts, ref = np.zeros(8), np.zeros(8)
    for _ in range(3000):
        args = [*(rng.normal(size=11) * rng.choice([0.01, 0.3, 3.0])).tolist(), float(rng.integers(0, 5))]
        total = accumulate(parts, *args, table)
        ref += components(*args, table)
        assert np.array_equal(parts, ref) and total == ref.sum()
