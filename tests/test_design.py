"""Gain design: Lyapunov (13), observer equation (38), Hurwitz checks, pole placement.

Oracles: the Kronecker-product linear system for Lyapunov equations (independent of
scipy's Bartels-Stewart), the printed/corrected K_C eigenvalues of reports/ERRATA.md (item 1), and
characteristic polynomials written out by hand.
"""
import numpy as np
import pytest

from it2exp.control.design import (check_hurwitz, controller_gain_from_poles, lyapunov,
                                   observer_gain_from_poles, observer_riccati, spr_residual)
from it2exp.plants import canonical_form

A, B, C = canonical_form((2, 2))
K_C_PRINTED = np.array([[0, 20], [0, 20], [5, 0], [5, 0]], float)
K_C = K_C_PRINTED[:, ::-1]
K_O = np.array([[80, 0], [800, 0], [0, 80], [0, 800]], float)


def kronecker_lyapunov(A_cl, Q):
    """Solve A_clᵀP + PA_cl = −Q as (I⊗A_clᵀ + A_clᵀ⊗I) vec(P) = −vec(Q)."""
    n = A_cl.shape[0]
    L = np.kron(np.eye(n), A_cl.T) + np.kron(A_cl.T, np.eye(n))
    return np.linalg.solve(L, -Q.reshape(-1, order="F")).reshape(n, n, order="F")


def test_lyapunov_matches_kronecker_oracle_and_is_positive_definite():
    rng = np.random.default_rng(0)
    Q = rng.standard_normal((4, 4))
    Q = Q @ Q.T + 4 * np.eye(4)
    sol = lyapunov(A - B @ K_C.T, Q)
    np.testing.assert_allclose(sol.P, kronecker_lyapunov(A - B @ K_C.T, Q), rtol=1e-10, atol=1e-12)
    assert sol.residual < 1e-9
    assert np.all(np.linalg.eigvalsh(sol.P) > 0)


def test_printed_kc_is_unstable_and_corrected_kc_gives_stated_polynomials():
    with pytest.raises(ValueError, match=r"not Hurwitz .*\+10\.9"):
        check_hurwitz("K_C", A - B @ K_C_PRINTED.T)
    eig = check_hurwitz("K_C", A - B @ K_C_PRINTED.T, allow_unstable=True)
    assert np.isclose(eig.real.max(), 10.916, atol=1e-3)
    got = np.sort_complex(check_hurwitz("K_C", A - B @ K_C.T))
    want = np.sort_complex(np.concatenate([np.roots([1, 20, 20]), np.roots([1, 5, 5])]))
    np.testing.assert_allclose(got, want, rtol=1e-10)


def test_observer_equation_reduces_to_lyapunov_for_R_equal_2rho2():
    rho = 0.04
    A_obs = A - K_O @ C.T
    sol = observer_riccati(A_obs, C, np.eye(4), 2 * rho**2 * np.eye(2), rho)
    np.testing.assert_allclose(sol.P, kronecker_lyapunov(A_obs, np.eye(4)), rtol=1e-10, atol=1e-13)
    # another R: the C-term no longer vanishes; check (38) residual directly
    R = 4 * rho**2 * np.eye(2)
    sol2 = observer_riccati(A_obs, C, np.eye(4), R, rho)
    lhs = A_obs.T @ sol2.P + sol2.P @ A_obs + np.eye(4) - 2 * C @ (np.linalg.inv(R) - np.eye(2) / (2 * rho**2)) @ C.T
    assert np.abs(lhs).max() < 1e-8
    assert not np.allclose(sol2.P, sol.P)


def test_spr_condition_p2b_equals_c_fails_for_relative_degree_two():
    """Errata 4: C(sI − A + K_O Cᵀ)⁻¹B = 1/(s² + 80s + 800) is not SPR, so P₂B = C cannot hold."""
    sol = observer_riccati(A - K_O @ C.T, C, np.eye(4), 2 * 0.04**2 * np.eye(2), 0.04)
    assert spr_residual(sol.P, B, C) > 0.1


def test_pole_placement_reproduces_paper_gains_and_block_polynomials():
    np.testing.assert_allclose(controller_gain_from_poles((2, 2), [np.roots([1, 20, 20]), np.roots([1, 5, 5])]), K_C)
    np.testing.assert_allclose(observer_gain_from_poles((2, 2), [np.roots([1, 80, 800])] * 2), K_O, rtol=1e-12)
    r = (1, 3)
    A3, B3, C3 = canonical_form(r)
    Kc = controller_gain_from_poles(r, [[-2.0], [-1.0, -2.0, -3.0]])
    Ko = observer_gain_from_poles(r, [[-10.0], [-4.0, -5.0, -6.0]])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A3 - B3 @ Kc.T).real), [-3, -2, -2, -1], atol=1e-9)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A3 - Ko @ C3.T).real), [-10, -6, -5, -4], atol=1e-9)


@pytest.mark.parametrize("poles, match", [
    ([[1.0, -2.0], [-1.0, -2.0]], "left half plane"),
    ([[-1.0], [-1.0, -2.0]], "needs 2 poles"),
    ([[-1.0, -2.0]], "one list of poles per output"),
    ([[-1 + 1j, -2.0], [-1.0, -2.0]], "conjugate"),
])
def test_bad_poles_are_refused(poles, match):
    with pytest.raises(ValueError, match=match):
        controller_gain_from_poles((2, 2), poles)


def test_non_finite_or_misshapen_matrices_are_refused():
    with pytest.raises(ValueError, match="Q: must have shape"):
        lyapunov(A - B @ K_C.T, np.eye(3))
    with pytest.raises(ValueError, match="A_cl: must be finite"):
        lyapunov(np.full((4, 4), np.nan), np.eye(4))
    with pytest.raises(ValueError, match="rho"):
        observer_riccati(A - K_O @ C.T, C, np.eye(4), np.eye(2), 0.0)
