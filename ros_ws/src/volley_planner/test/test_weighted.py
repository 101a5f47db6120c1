"""Weighted sum of derivatives (Sec. III-C): eq. 18 vs the least squares of eq. 16 vs the exact
optimum of eq. 15 (Euler-Lagrange). Prints the gap figures quoted in weighted.py."""

import numpy as np
import pytest

from volley_planner.deformation.deformation import boundary_differences, deform_trajectory
from volley_planner.deformation.lte import lte_deform
from volley_planner.deformation.weighted import (
    deviation_cost,
    literal_weighted_sum,
    paper_weighted_deformation,
    weighted_deformation,
    weighted_optimum,
)

from test_deformation import TIMES, original, random_conditions

BETAS = [  # (β_1..β_n): mild, stiff (boundary layers), repeated-ish and zero lower weights
    [1.0, 1.0],
    [1e4, 1.0],
    [1e8, 1.0],
    [0.0, 1e3, 1.0],
    [1e4, 2e2, 1.0],
    [1.0, 2.0, 3.0, 1.0],
    [1e6, 3e4, 3e2, 1.0],
    [0.0, 0.0, 0.0, 1.0],
]


def states_of(x_o, times, n):
    return np.stack([x_o(times, k) for k in range(n)], axis=1)


@pytest.mark.parametrize("betas", BETAS, ids=str)
def test_exact_optimum_meets_boundary_conditions_and_euler_lagrange(betas):
    n = len(betas)
    rng = np.random.default_rng(n)
    times = TIMES[2]
    x_o = original(3)
    cond = random_conditions(rng, times, n, 3)
    opt = weighted_optimum(cond, x_o, betas)
    diff, _ = boundary_differences(cond.states, states_of(x_o, times, n))
    h = np.diff(times)
    for j in range(times.size - 1):  # normalised local time, both ends of each piece
        lo, hi = times[j], times[j + 1]
        for k in range(n):
            for t_end, jb in ((lo, j), (hi, j + 1)):
                t_eval = np.array([t_end if t_end == lo else hi])
                if t_end == hi and j + 1 < times.size - 1:
                    t_eval = np.array([np.nextafter(hi, lo)])  # left piece at its end
                got = opt.evaluate(t_eval, k)[0] * h[j] ** k
                want = diff[jb, k] * h[j] ** k
                assert np.abs(got - want).max() <= 1e-9 * max(1.0, np.abs(want).max()), (j, k)
    t = np.linspace(0.01, 0.74, 41)  # Σ (-1)^i β_i x^(2i) = 0 inside the intervals
    terms = [(-1) ** i * betas[i - 1] * opt.evaluate(t, 2 * i) for i in range(1, n + 1)]
    assert np.abs(sum(terms)).max() <= 1e-9 * max(np.abs(x).max() for x in terms)


@pytest.mark.parametrize("betas", BETAS, ids=str)
def test_exact_optimum_is_optimal(betas):
    """J(exact) <= J(eq. 18) and <= J of admissible perturbations of it."""
    n = len(betas)
    rng = np.random.default_rng(10 + n)
    times = TIMES[2]
    x_o = original(2)
    cond = random_conditions(rng, times, n, 2)
    opt = weighted_optimum(cond, x_o, betas)
    eq18 = paper_weighted_deformation(cond, x_o, betas)
    j_opt = deviation_cost(opt, times, betas, subintervals=32)
    j_18 = deviation_cost(eq18, times, betas, subintervals=32)
    assert j_opt <= j_18 * (1 + 1e-9)
    for _ in range(5):
        bumps = rng.normal(size=(times.size - 1, 2, 2)) * 10.0 ** rng.uniform(-3, 1)
        assert deviation_cost(Perturbed(opt, times, n, bumps), times, betas, subintervals=32) > j_opt


class Perturbed:
    """part + η, η = s^n (1-s)^n (a + b s) per interval: zero with n-1 derivatives at the ends."""

    def __init__(self, part, times, n, bumps):
        self.part, self.times, self.bumps = part, times, bumps
        P = np.polynomial.polynomial
        self.base = P.polymul(P.polypow([0, 1], n), P.polypow([1, -1], n))

    def evaluate(self, t, r):
        P = np.polynomial.polynomial
        out = self.part.evaluate(t, r)
        times = self.times
        j = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
        for jj in range(times.size - 1):
            sel = j == jj
            h = times[jj + 1] - times[jj]
            for c in range(out.shape[1]):
                p = P.polyder(P.polymul(self.base, self.bumps[jj, :, c]), r)
                out[sel, c] += P.polyval((t[sel] - times[jj]) / h, p) / h**r
        return out


def test_eq18_is_the_hermite_spline_and_the_literal_sum_is_not_admissible():
    rng = np.random.default_rng(3)
    times = TIMES[2]
    x_o = original(3)
    for betas in ([1.0, 1.0], [5.0, 0.1, 1.0], [1.0, 1.0, 1.0, 1.0]):
        n = len(betas)
        cond = random_conditions(rng, times, n, 3)
        eq18 = paper_weighted_deformation(cond, x_o, betas)
        np.testing.assert_array_equal(eq18.coeffs, deform_trajectory(cond, x_o, n).coeffs)
        lit = literal_weighted_sum(cond, x_o, betas)
        np.testing.assert_allclose(lit.apply(x_o(times, 0), times), cond.states[:, 0], atol=1e-12)
        vel_err = np.abs(lit.apply(x_o(times, 1), times, 1) - cond.states[:, 1]).max()
        assert vel_err > 1e-3  # misses the velocity conditions (1c)
    assert weighted_deformation(cond, x_o, betas).coeffs.shape == eq18.coeffs.shape
    assert weighted_deformation(cond, x_o, betas, exact=True).evaluate(times).shape == (3, 3)


def test_only_highest_weight_reduces_to_the_spline():
    rng = np.random.default_rng(4)
    times = TIMES[3]
    x_o = original(1)
    for n in (1, 2, 3, 4):
        cond = random_conditions(rng, times, n, 1)
        betas = np.eye(n)[-1]
        t = np.linspace(times[0], times[-1], 400)
        spline = deform_trajectory(cond, x_o, n).evaluate(t)
        np.testing.assert_allclose(
            weighted_optimum(cond, x_o, betas).evaluate(t), spline, atol=1e-9 * max(1.0, np.abs(spline).max())
        )


def test_least_squares_eq16_converges_to_exact_optimum_not_to_eq18():
    """The discrete weighted LTE (eq. 16) has the exact optimum of eq. 15 as its limit."""
    rng = np.random.default_rng(6)
    times = TIMES[2]
    x_o = original(3)
    betas = [1e4, 1.0]  # κ = h √(β1/β2) = 37.5: a large gap between eq. 18 and eq. 15
    cond = random_conditions(rng, times, 2, 3)
    opt = weighted_optimum(cond, x_o, betas)
    eq18 = paper_weighted_deformation(cond, x_o, betas)
    to_opt, to_18 = [], []
    ks = [50, 100, 200, 400, 800]
    for k in ks:
        t = np.linspace(0, 0.75, 2 * k + 1)
        p = lte_deform(t, x_o(t, 0), cond, 2, betas=betas)
        to_opt.append(np.abs(p - opt.apply(x_o(t, 0), t)).max())
        to_18.append(np.abs(p - eq18.apply(x_o(t, 0), t)).max())
    print("\neq. 16 LS, n_d =", [2 * k + 1 for k in ks])
    print("  max |LS - exact eq. 15| :", " ".join(f"{e:.2e}" for e in to_opt))
    print("  max |LS - eq. 18|       :", " ".join(f"{e:.2e}" for e in to_18))
    assert np.all(np.diff(to_opt) < 0) and to_opt[-1] < 0.1 * to_opt[0]
    assert min(to_18) > 10 * to_opt[-1]


def test_report_gap_between_eq18_and_exact_optimum():
    """Excess cost of eq. 18 over the exact optimum vs κ = h √(β_{n-1}/β_n) (printed)."""
    rng = np.random.default_rng(3)
    times = np.array([0.0, 1.0])
    rows = {}
    for n in (2, 3):
        for kappa in (0.3, 1.0, 3.0, 10.0, 100.0):
            betas = np.zeros(n)
            betas[-1], betas[-2] = 1.0, kappa**2
            gaps, dev = [], []
            for _ in range(10):
                cond = random_conditions(rng, times, n, 1)
                zero = np.zeros_like(cond.states)
                opt, eq18 = weighted_optimum(cond, zero, betas), paper_weighted_deformation(cond, zero, betas)
                sub = max(16, int(kappa))
                gaps.append(deviation_cost(eq18, times, betas, sub) / deviation_cost(opt, times, betas, sub) - 1)
                t = np.linspace(0, 1, 201)
                dev.append(np.abs(eq18.evaluate(t) - opt.evaluate(t)).max() / np.abs(cond.states[:, 0]).max())
            rows[n, kappa] = (np.median(gaps), np.max(gaps), np.median(dev))
    print("\nn  kappa   J18/Jopt-1 (median, worst)   max|x18-xopt|/max|x_b| (median)")
    for (n, kappa), (med, worst, dev) in rows.items():
        print(f"{n}  {kappa:5g}   {med:9.2e} {worst:9.2e}           {dev:9.2e}")
    assert rows[2, 0.3][1] < 1e-4 and rows[2, 10.0][0] > 0.01
