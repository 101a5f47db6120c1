"""Spline deformation (Sec. III): boundary conditions, optimality (eq. 1a), LTE convergence."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.interpolate import BPoly

from volley_planner.deformation.deformation import (
    BoundaryConditions,
    Deformation,
    GridDeformer,
    boundary_differences,
    deform_trajectory,
    falling_factorial,
    hermite_matrix,
    states_from_samples,
)
from volley_planner.deformation.lte import lte_deform, pinned_samples
from volley_planner.deformation.weighted import deviation_cost


def original(dim):
    """x_o: smooth analytic motion, original(t, k) = k-th derivative, shape (len(t), dim)."""
    w = np.array([3.0, 5.0, 7.0, 2.0])[:dim]
    a = np.array([0.4, -0.3, 0.2, 0.5])[:dim]

    def x_o(t, k):
        t = np.asarray(t, float)[:, None]
        return a * w**k * np.sin(w * t + k * np.pi / 2) + (0.1 * t if k == 0 else 0.1 if k == 1 else 0.0)

    return x_o


def random_conditions(rng, times, order, dim):
    return BoundaryConditions(times, rng.normal(size=(len(times), order, dim)))


def poly_derivative_at(coeffs, s, r):
    """r-th s-derivative of the ascending power series coeffs (m, d) at scalar s."""
    powers = np.arange(coeffs.shape[0])
    with np.errstate(invalid="ignore"):
        basis = np.where(powers >= r, float(s) ** np.maximum(powers - r, 0), 0.0)
    return (basis * falling_factorial(powers, r)) @ coeffs


def test_hermite_matrix_inverts_end_conditions():
    for n in range(1, 5):
        h = hermite_matrix(n)
        for col in range(2 * n):  # unit end data -> polynomial with exactly that end data
            c = h[:, col][:, None]
            got = [poly_derivative_at(c, 0.0, k)[0] for k in range(n)] + [
                poly_derivative_at(c, 1.0, k)[0] for k in range(n)
            ]
            np.testing.assert_allclose(got, np.eye(2 * n)[col], atol=1e-14)
    np.testing.assert_array_equal(hermite_matrix(2), [[1, 0, 0, 0], [0, 1, 0, 0], [-3, -2, 3, -1], [2, 1, -2, 1]])


TIMES = {  # boundary times t_b: one phase, two phases (hit at t_h), three phases; lengths
    1: np.array([0.0, 0.75]),  # from 1 ms to 10 s to show the check is scale-aware
    2: np.array([0.0, 0.375, 0.75]),
    3: np.array([0.0, 1e-3, 0.5, 10.5]),
}


@pytest.mark.parametrize("order", [1, 2, 3, 4])
@pytest.mark.parametrize("phases", [1, 2, 3])
@pytest.mark.parametrize("dim", [1, 3])
def test_every_boundary_condition_met(order, phases, dim):
    rng = np.random.default_rng(100 * order + 10 * phases + dim)
    times = TIMES[phases]
    cond = random_conditions(rng, times, order, dim)
    x_o = original(dim)
    d = deform_trajectory(cond, x_o, order)
    assert d.coeffs.shape == (phases, 2 * order, dim) and d.degree == 2 * order - 1
    diff, offset = boundary_differences(cond.states, np.stack([x_o(times, k) for k in range(order)], 1))
    np.testing.assert_array_equal(offset, cond.states[0, 0] - x_o(times[:1], 0)[0])
    h = np.diff(times)
    # Scale-aware: the error of p^(k)(s) from float coefficients is ~eps Σ_i |c_i| i!/(i-k)!,
    # the size of the terms summed; in normalised local time that is ~ the data, in physical
    # time it would carry h^-k. Septic pieces next to a 10 s interval have terms ~1e3x the
    # end value, so a bound relative to the end value alone would not be meaningful.
    powers = np.arange(2 * order)
    term_size = [[np.abs(d.coeffs[j]).T @ falling_factorial(powers, k) for k in range(order)] for j in range(phases)]
    for j in range(phases):  # normalised local time: both ends of every piece, 1e-12
        for k in range(order):
            for s, jb in ((0.0, j), (1.0, j + 1)):
                want = h[j] ** k * diff[jb, k]
                got = poly_derivative_at(d.coeffs[j], s, k)
                assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(1.0, term_size[j][k]))
    for k in range(order):  # physical units, through the public evaluate/apply
        x_d = d.apply(x_o(times, k), times, k)
        piece = np.minimum(np.arange(len(times)), phases - 1)  # evaluate uses the right piece
        scale = (
            1.0
            + np.abs(cond.states[:, k])
            + np.abs(x_o(times, k))
            + np.array([term_size[j][k] for j in piece]) / h[piece, None] ** k
        )
        assert np.all(np.abs(x_d - cond.states[:, k]) <= 1e-12 * scale)


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_matches_scipy_hermite_interpolation(order):
    """Independent check: each piece is the two-point Hermite interpolant (scipy BPoly)."""
    rng = np.random.default_rng(order)
    times = TIMES[3]
    cond = random_conditions(rng, times, order, 2)
    orig = rng.normal(size=cond.states.shape)
    d = deform_trajectory(cond, orig, order)
    diff, _ = boundary_differences(cond.states, orig)
    t = np.linspace(times[0], times[-1], 501)
    for c in range(2):
        ref = BPoly.from_derivatives(times, [diff[j, :, c] for j in range(len(times))])
        for r in range(order + 1):
            np.testing.assert_allclose(
                d.evaluate(t, r)[:, c], ref(t, r), rtol=1e-9, atol=1e-9 * np.abs(ref(t, r)).max()
            )


class Perturbed:
    """x_s + η with η vanishing with n-1 derivatives at every boundary (admissible, eq. 44)."""

    def __init__(self, base: Deformation, bumps):
        self.base, self.bumps = base, bumps  # bumps[j]: (m, d) ascending coefficients in s

    def evaluate(self, t, derivative=0):
        out = self.base.evaluate(t, derivative)
        b = self.base.breakpoints
        j = np.clip(np.searchsorted(b, t, side="right") - 1, 0, b.size - 2)
        for jj, c in enumerate(self.bumps):
            sel = j == jj
            if not sel.any():
                continue
            h = b[jj + 1] - b[jj]
            s = (t[sel] - b[jj]) / h
            dc = np.polynomial.polynomial.polyder(c, derivative, axis=0)
            out[sel] += np.polynomial.polynomial.polyval(s, dc).T / h**derivative
        return out


def bump_coefficients(rng, order, dim, amplitude):
    """s^n (1-s)^n q(s), q random of degree 0..3: zero with n-1 derivatives at s = 0, 1."""
    base = np.polynomial.polynomial.polypow([0.0, 1.0], order)
    base = np.polynomial.polynomial.polymul(base, np.polynomial.polynomial.polypow([1.0, -1.0], order))
    q = rng.normal(size=(rng.integers(1, 5), dim)) * amplitude
    return np.stack([np.polynomial.polynomial.polymul(base, q[:, c]) for c in range(dim)], axis=1)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    order=st.integers(1, 4),
    phases=st.integers(1, 3),
    dim=st.sampled_from([1, 3]),
    amplitude=st.floats(1e-3, 10.0),
)
def test_spline_minimises_nth_derivative_deviation(seed, order, phases, dim, amplitude):
    """Eq. 1a: every admissible perturbation has a larger J; J(x+η) = J(x) + J(η) (Appendix A)."""
    rng = np.random.default_rng(seed)
    times = TIMES[phases]
    x_o = original(dim)
    cond = random_conditions(rng, times, order, dim)
    d = deform_trajectory(cond, x_o, order)
    bumps = [bump_coefficients(rng, order, dim, amplitude) for _ in range(phases)]
    pert = Perturbed(d, bumps)
    for k in range(order):  # the perturbed motion is admissible
        np.testing.assert_allclose(
            pert.evaluate(times, k),
            d.evaluate(times, k),
            rtol=0,
            atol=1e-9 * max(1.0, np.abs(d.evaluate(times, k)).max()),
        )
    betas = np.eye(order)[-1]

    class Deviation:  # x_d^(n) - x_o^(n) computed from x_d, as eq. 1a reads
        def __init__(self, part):
            self.part = part

        def evaluate(self, t, r):
            x_d = self.part.evaluate(t, r) + x_o(t, r)
            return x_d - x_o(t, r)

    j_spline = deviation_cost(Deviation(d), times, betas, subintervals=4)
    j_pert = deviation_cost(Deviation(pert), times, betas, subintervals=4)
    j_bump = deviation_cost(
        Perturbed(Deformation(d.breakpoints, np.zeros_like(d.coeffs), d.offset), bumps), times, betas, subintervals=4
    )
    assert j_pert > j_spline
    assert abs(j_pert - j_spline - j_bump) <= 1e-8 * (j_pert + j_spline)


def test_two_phase_hit_example_is_c_n_minus_1():
    """The paper's Sec. V-D motion: rest -> hit (x_h, ẋ_h) at t_h = 0.375 s -> rest, cubic."""
    rest = np.array([1.3, 0.3, np.pi / 4])
    times = np.array([0.0, 0.375, 0.75])
    pos = np.stack([rest, [1.1, 0.5, 0.64], rest])
    vel = np.array([[0, 0, 0], [-1.0, 0.7, 0.0], [0, 0, 0]])
    cond = BoundaryConditions.from_derivatives(times, [pos, vel])
    x_o = original(3)
    d = deform_trajectory(cond, x_o, 2)
    left = d.coeffs[0]  # the first piece at s = 1 is the left limit at t_h
    h0 = times[1] - times[0]
    for k in range(2):
        np.testing.assert_allclose(
            poly_derivative_at(left, 1.0, k) / h0**k + x_o(times[1:2], k)[0] + (d.offset if k == 0 else 0),
            cond.states[1, k],
            atol=1e-12,
        )
        np.testing.assert_allclose(d.apply(x_o(times, k), times, k), cond.states[:, k], atol=1e-12)
    a_left = poly_derivative_at(left, 1.0, 2) / h0**2
    a_right = d.evaluate(times[1:2], 2)[0]
    assert np.abs(a_left - a_right).max() > 1e-3  # acceleration jumps at the hit: C^1, not C^2


def test_grid_deformer_matches_general_path():
    rng = np.random.default_rng(7)
    times = np.array([0.0, 0.375, 0.75])
    t = np.linspace(0, 0.75, 751)
    x_o = original(3)
    for order in (1, 2, 3, 4):
        cond = random_conditions(rng, times, order, 3)
        orig = np.stack([x_o(times, k) for k in range(order)], 1)
        d = deform_trajectory(cond, orig, order)
        g = GridDeformer(times, t, order, derivatives=range(order + 1))
        for r in range(order + 1):
            np.testing.assert_allclose(
                g.deform(x_o(t, r), cond.states, orig, r),
                d.apply(x_o(t, r), t, r),
                rtol=1e-12,
                atol=1e-12 * np.abs(d.evaluate(t, r)).max(),
            )
        np.testing.assert_allclose(g.deformation(cond.states, orig).coeffs, d.coeffs, atol=1e-13)


def test_states_from_samples_exact_on_grid():
    t = np.linspace(0, 0.75, 751)
    x_o = original(3)
    times = np.array([0.0, 0.375, 0.75])
    got = states_from_samples(t, [x_o(t, 0), x_o(t, 1)], times)
    np.testing.assert_array_equal(got, np.stack([x_o(times, 0), x_o(times, 1)], 1))


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        BoundaryConditions([0.0, 0.0], np.zeros((2, 1, 1)))  # not increasing
    with pytest.raises(ValueError):
        BoundaryConditions([0.0, 1.0], np.zeros((3, 1, 1)))  # wrong count
    with pytest.raises(ValueError):
        BoundaryConditions([0.0, 1.0], np.full((2, 1, 1), np.nan))
    cond = BoundaryConditions([0.0, 1.0], np.zeros((2, 2, 3)))
    with pytest.raises(ValueError):
        deform_trajectory(cond, np.zeros((2, 2, 3)), 3)  # needs acceleration
    with pytest.raises(ValueError):
        deform_trajectory(cond, np.zeros((2, 2, 2)), 2)  # wrong dimension
    d = deform_trajectory(cond, np.zeros((2, 2, 3)), 2)
    with pytest.raises(ValueError):
        d.evaluate([1.5])
    assert d.evaluate(0.5).shape == (3,)


# --- LTE (eqs. 8-12) as the reference -------------------------------------------------------


def lte_errors(order, ks, solver):
    """max |P_LTE - x_d(spline)| / max |x_d - x_o| for n_d = 2k+1 samples over t_b = [0, .375, .75]."""
    rng = np.random.default_rng(11 + order)
    times = np.array([0.0, 0.375, 0.75])
    x_o = original(3)
    cond = random_conditions(rng, times, order, 3)
    d = deform_trajectory(cond, x_o, order)
    errs = []
    for k in ks:
        t = np.linspace(0, 0.75, 2 * k + 1)
        spline = d.apply(x_o(t, 0), t)
        p = lte_deform(t, x_o(t, 0), cond, order, solver=solver)
        np.testing.assert_allclose(p[[0, k, 2 * k]], cond.states[:, 0], atol=1e-12)
        errs.append(np.abs(p - spline).max() / np.abs(spline - x_o(t, 0)).max())
    return np.array(errs)


@pytest.mark.parametrize("order,solver", [(2, "banded"), (3, "differences"), (4, "differences")])
def test_lte_converges_to_spline(order, solver):
    ks = np.array([25, 50, 100, 200, 400, 800, 3200 if solver == "differences" else 1600])
    errs = lte_errors(order, ks, solver)
    print(
        f"\nLTE(n={order}, {solver}) vs spline, n_d = {list(2 * ks + 1)}: rel. max error "
        + " ".join(f"{e:.2e}" for e in errs)
    )
    assert np.all(np.diff(errs) < 0)
    rate = -np.polyfit(np.log(2 * ks + 1), np.log(errs), 1)[0]
    print(f"observed order of convergence {rate:.2f} (expected 1: one-sided derivative constraints)")
    assert rate > 0.9 and errs[-1] < 1e-3


def test_lte_is_exact_for_linear():
    errs = lte_errors(1, [25, 400], "banded")
    assert errs.max() < 1e-12


def test_lte_differences_solver_is_the_exact_discrete_minimiser():
    """For one derivative the LTE minimiser is, per interval, the degree-(2n-1) polynomial in
    the sample index through the 2n pinned samples (normal equations: Δ^(2n) Q = 0 at every
    free sample). Checked in exact rational arithmetic."""
    rng = np.random.default_rng(5)
    times = np.array([0.0, 0.1])
    t = np.linspace(0, 0.1, 101)
    x_o = original(1)
    for order in (2, 3, 4):
        cond = random_conditions(rng, times, order, 1)
        idx, val = pinned_samples(t, cond, order)
        q = val[:, 0] - x_o(t, 0)[idx, 0]
        exact = []
        for i in range(t.size):  # Lagrange interpolation through the pinned samples, exactly
            acc = Fraction(0)
            for a, qa in zip(idx, q):
                w = Fraction(1)
                for b in idx:
                    if b != a:
                        w *= Fraction(i - int(b), int(a) - int(b))
                acc += w * Fraction(qa)
            exact.append(float(acc))
        got = lte_deform(t, x_o(t, 0), cond, order, solver="differences")[:, 0] - x_o(t, 0)[:, 0]
        assert np.abs(got - exact).max() <= 1e-12 * np.abs(exact).max()


def test_lte_solvers_agree_to_their_conditioning():
    """Banded Cholesky and KKT agree with the exact-minimiser solver to ~cond(normal eqs.)·eps,
    cond ≈ (n_seg/π)^(2n): the reason the "differences" solver exists."""
    rng = np.random.default_rng(5)
    times = np.array([0.0, 0.1, 0.3])
    t = np.linspace(0, 0.3, 301)
    x_o = original(3)
    for order in (1, 2, 3, 4):
        cond = random_conditions(rng, times, order, 3)
        ref = lte_deform(t, x_o(t, 0), cond, order, solver="differences")
        scale = np.abs(ref - x_o(t, 0)).max()
        tol = max(1e-12, (200 / np.pi) ** (2 * order) * 1e-16)
        for solver in ("banded", "kkt"):
            p = lte_deform(t, x_o(t, 0), cond, order, solver=solver)
            assert np.abs(p - ref).max() <= tol * scale, (order, solver)


def test_lte_rejects_off_grid_boundaries():
    cond = BoundaryConditions([0.0, 0.3755, 0.75], np.zeros((3, 2, 1)))
    t = np.linspace(0, 0.75, 751)
    with pytest.raises(ValueError):
        lte_deform(t, np.zeros((751, 1)), cond, 2)
