"""Theorem-1 check (it2exp/control/theory.py).

Oracles independent of the module: scipy.linalg.solve_continuous_are (a CARE with a zero
input matrix is the Lyapunov equation (38)) and scipy.linalg.eigvals; the closed-form
minimum of Re 1/((jω)² + 80jω + 800) by scipy.optimize; finite differences of τ(t) on a
grid; hand-built parameter sets that satisfy, or violate, each condition.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import linalg, optimize

from it2exp.compose import compose
from it2exp.control import theory
from it2exp.report import cli as report_cli
from it2exp.delay import ConstantDelay, NoDelay, SinusoidalDelay
from it2exp.plants import canonical_form

ROOT = Path(__file__).resolve().parent.parent
A, B, C = canonical_form((2, 2))
K_C = np.array([[20, 0], [20, 0], [0, 5], [0, 5]], float)
K_O = np.array([[80, 0], [800, 0], [0, 80], [0, 800]], float)
RHO = 0.04
I4, I2 = np.eye(4), np.eye(2)


def rows(conditions):
    return {c.key: c for c in conditions}


def paper_rows(R=2 * RHO**2 * I2, Q1=I4, Q2=I4, K_C=K_C, K_O=K_O, rho=RHO):
    return rows(theory.linear_conditions(A, B, C, K_C, K_O, Q1, Q2, R, rho))


# ---- (38) against scipy's CARE ----------------------------------------------------------
@pytest.mark.parametrize("R_scale", [2.0, 1.0, 4.0])
def test_38_against_scipy_care(R_scale):
    R = R_scale * RHO**2 * I2
    W = I4 - 2 * C @ (np.linalg.inv(R) - I2 / (2 * RHO**2)) @ C.T
    # AᵀX + XA − X B₀ B₀ᵀ X + W = 0 with B₀ = 0 is (38)
    X = linalg.solve_continuous_are(A - K_O @ C.T, np.zeros((4, 1)), W, np.eye(1))
    r = paper_rows(R=R)
    lam = np.linalg.eigvalsh(X).min()
    assert r["P2_38"].margin == pytest.approx(lam, rel=1e-8)
    assert r["P2_38"].holds == (lam > 0)
    assert r["P2B_C"].margin == pytest.approx(-np.linalg.norm(X @ B - C), rel=1e-8)
    assert r["W38"].margin == pytest.approx(np.linalg.eigvalsh(W).min(), rel=1e-12)


def test_definition2_as_printed_does_not_guarantee_38():
    """Errata 10a: R = ρ²I meets R⁻¹ ≥ 2ρ²I, yet (38) has no P₂ > 0; R = 4ρ²I gives P₂ > 0
    but u_inf no longer covers the completed square of (60)."""
    r = paper_rows(R=RHO**2 * I2)
    assert r["def2_printed"].holds and r["def2_printed"].margin == pytest.approx(1 / RHO**2 - 2 * RHO**2)
    assert not r["W38"].holds and r["W38"].margin == pytest.approx(1 - 2 * (1 / RHO**2 - 1 / (2 * RHO**2)))
    assert not r["P2_38"].holds and r["P2_38"].margin < 0
    r = paper_rows(R=4 * RHO**2 * I2)
    assert r["P2_38"].holds
    assert not r["R_completion"].holds
    assert r["R_completion"].margin == pytest.approx(1 / (4 * RHO**2) - 1 / (2 * RHO**2))
    assert not r["P2_14_38"].holds and r["P2_14_38"].margin < 0
    # Sec. 5.1's R = 2ρ²I: every R-row holds, the two of them on the boundary (margin 0)
    r = paper_rows()
    for key in ("def2_printed", "R_completion", "W38", "P2_38", "P2_14_38"):
        assert r[key].holds, key
    assert abs(r["R_completion"].margin) < 1e-9 and abs(r["P2_14_38"].margin) < 1e-9


def test_definition2_violated_reports_negative_margin():
    r = paper_rows(R=I2, rho=1.0)  # R⁻¹ = 1 < 2ρ² = 2
    assert not r["def2_printed"].holds
    assert r["def2_printed"].margin == pytest.approx(-1.0)


# ---- Hurwitz and P₁ (13), against scipy eigvals -----------------------------------------
def test_hurwitz_margins_against_scipy_eigvals_and_printed_kc_fails():
    r = paper_rows()
    assert r["hurwitz_c"].holds and r["hurwitz_o"].holds
    assert r["hurwitz_c"].margin == pytest.approx(-linalg.eigvals(A - B @ K_C.T).real.max(), rel=1e-12)
    assert r["hurwitz_o"].margin == pytest.approx(-linalg.eigvals(A - K_O @ C.T).real.max(), rel=1e-12)
    r = paper_rows(K_C=K_C[:, ::-1])  # as printed (errata 1): an eigenvalue at +10.916
    assert not r["hurwitz_c"].holds and r["hurwitz_c"].margin == pytest.approx(-10.916, abs=1e-3)
    assert not r["P1"].holds and r["P1"].margin < 0


# ---- a parameter set that satisfies every linear condition, including (14) ----------------
def test_constructed_relative_degree_one_set_satisfies_every_linear_condition():
    """r_i = 1: A = 0, B = C = I. K_O = kI and Q₂ = 2kI give P₂ = I, so P₂B = C, and
    1/(s + k) is SPR. R = 2ρ²I."""
    A1, B1, C1 = canonical_form((1, 1))
    k, c = 7.0, 3.0
    conds = theory.linear_conditions(A1, B1, C1, c * I2, k * I2, I2, 2 * k * I2, 2 * RHO**2 * I2, RHO)
    for cond in conds:
        assert cond.holds, (cond.key, cond.margin, cond.detail)
    r = rows(conds)
    assert r["P2B_C"].margin == pytest.approx(0.0, abs=1e-12)
    assert r["SPR"].margin > 0
    assert r["hurwitz_o"].margin == pytest.approx(k)
    # the same system with Q₂ = kI: P₂ = I/2, P₂B − C = −I/2
    r = rows(theory.linear_conditions(A1, B1, C1, c * I2, k * I2, I2, k * I2, 2 * RHO**2 * I2, RHO))
    assert not r["P2B_C"].holds and r["P2B_C"].margin == pytest.approx(-np.linalg.norm(-I2 / 2))
    assert r["SPR"].holds  # SPR is a property of the triple, not of Q₂


def test_spr_margin_of_the_paper_observer_matches_closed_form():
    """min_ω Re 1/(800 − ω² + 80jω) < 0 (errata 4): no K_O of this form, no Q₂, gives (14)."""
    re = lambda u: (800 - u) / ((800 - u) ** 2 + 6400 * u)  # u = ω²
    best = optimize.minimize_scalar(re, bounds=(800, 1e5), method="bounded", options={"xatol": 1e-6})
    cond = paper_rows()["SPR"]
    assert not cond.holds
    assert cond.margin < 0
    assert cond.margin == pytest.approx(best.fun, rel=1e-3)


# ---- delay bounds (2)–(3) against a grid --------------------------------------------------
@pytest.mark.parametrize("a, w, policy", [(0.04, 1.0, "abs"), (0.04, 1.0, "clip"), (0.3, 2.5, "abs"),
                                          (-0.2, 3.0, "clip"), (0.5, 4.0, "abs")])
def test_tau1_against_numerical_max_of_tau_dot(a, w, policy):
    delay = SinusoidalDelay(a, w, negative=policy)
    bounds = theory.delay_bounds(delay)
    t = np.linspace(0.0, 4 * np.pi / abs(w), 400_001)
    tau = np.array([delay.tau(x) for x in t])
    tau_dot = np.diff(tau) / np.diff(t)
    assert bounds.tau1 == pytest.approx(tau_dot.max(), rel=1e-4)
    assert bounds.tau0 == pytest.approx(tau.max(), rel=1e-6)
    assert bounds.tau_min == pytest.approx(tau.min(), abs=1e-12)
    r = rows(theory.delay_conditions(bounds))
    assert r["tau1"].holds == (abs(a * w) < 1)
    assert r["tau1"].margin == pytest.approx(1 - tau_dot.max(), rel=1e-4)


def test_fast_delay_violates_3_with_negative_margin():
    r = rows(theory.delay_conditions(theory.delay_bounds(SinusoidalDelay(0.5, 4.0))))
    assert not r["tau1"].holds and r["tau1"].margin == pytest.approx(-1.0)
    k = rows(theory.krasovskii_conditions(I4, I4, 2.0))
    assert not k["Q1_60"].holds and k["Q1_60"].margin == -math.inf


def test_constant_and_no_delay_bounds():
    assert theory.delay_bounds(NoDelay()) == theory.DelayBounds(0.0, 0.0, 0.0, "no delay: τ ≡ 0")
    b = theory.delay_bounds(ConstantDelay(0.1))
    assert (b.tau0, b.tau_min, b.tau1) == (0.1, 0.1, 0.0)


# ---- (60)–(61) ---------------------------------------------------------------------------
def test_gamma_star_against_eigenvalues():
    Q, tau1 = np.diag([3.0, 5.0]), 0.5
    g = theory.gamma_star(Q, tau1)
    assert g == pytest.approx(3.0 / (2 * 3.0))
    shifted = lambda gamma: np.linalg.eigvalsh(Q - 2 * (gamma + gamma / (1 - tau1)) * I2).min()
    assert shifted(0.999 * g) > 0 > shifted(1.001 * g)
    k = rows(theory.krasovskii_conditions(Q, Q, tau1))
    assert k["Q1_60"].holds and k["Q1_60"].margin == pytest.approx(g)
    k = rows(theory.krasovskii_conditions(Q, Q, tau1, gamma=0.4))
    assert k["Q2_60"].holds and k["Q2_60"].margin == pytest.approx(shifted(0.4))
    k = rows(theory.krasovskii_conditions(Q, Q, tau1, gamma=0.6))
    assert not k["Q2_60"].holds and k["Q2_60"].margin == pytest.approx(shifted(0.6))
    k = rows(theory.krasovskii_conditions(-I2, I2, 0.0))  # Q₁ not positive definite: no γ works
    assert not k["Q1_60"].holds and k["Q2_60"].holds


# ---- Assumptions 1, 2 and Remark 1 ---------------------------------------------------------
def test_growth_condition_linear_bounded_quadratic():
    n = 2
    M = np.array([[1.0, -2.0], [0.5, 3.0]])
    linear = theory.growth_condition(lambda x, xt: x @ M.T + 0.3 * xt, n)
    assert linear.holds and abs(linear.margin) < 1e-9
    bounded = theory.growth_condition(lambda x, xt: np.sin(xt), n)
    assert bounded.holds and bounded.margin > 0.5
    quadratic = theory.growth_condition(lambda x, xt: xt**2, n)
    assert not quadratic.holds and quadratic.margin == pytest.approx(-99.0, rel=1e-9)
    assert theory.growth_condition(None, n).holds


def test_input_gain_condition():
    assert theory.input_gain_condition(lambda X: np.broadcast_to(2 * I2, (len(X), 2, 2)), 2).margin == pytest.approx(2.0)
    singular = theory.input_gain_condition(lambda X: np.stack([np.diag([x[0], 1.0]) for x in X]), 2)
    assert not singular.holds and singular.margin == pytest.approx(0.0)


# ---- configs: the paper's cases -------------------------------------------------------------
@pytest.fixture(scope="module")
def frames():
    return {k: theory.evaluate(compose([f"experiment={k}"])) for k in ("case1", "case2", "case3")}


def test_paper_cases_are_not_covered_and_why(frames):
    for name, df in frames.items():
        assert list(df.columns) == list(theory.COLUMNS)
        assert df.key.iloc[-1] == "theorem1" and not df.holds.iloc[-1]
        failed = set(df.key[~df.holds & df.required]) - {"theorem1"}
        expected = {"P2B_C", "SPR"} | (set() if name == "case1" else {"assumption2"})
        assert failed == expected, name
    r3 = frames["case3"].set_index("key")
    assert not r3.loc["remark1", "holds"] and r3.loc["remark1", "margin"] == 0.0 and not r3.loc["remark1", "required"]
    r2 = frames["case2"].set_index("key")
    assert r2.loc["tau1", "margin"] == pytest.approx(0.96)
    assert frames["case1"].set_index("key").loc["tau1", "margin"] == 1.0


def test_config_path_reuses_design_and_follows_overrides():
    df = theory.evaluate(compose(["experiment=case1", "errata.kc=printed"])).set_index("key")
    assert not df.loc["hurwitz_c", "holds"] and df.loc["hurwitz_c", "margin"] == pytest.approx(-10.916, abs=1e-3)
    df = theory.evaluate(compose(["experiment=case1", "controller.R_scale=1"])).set_index("key")
    assert df.loc["def2_printed", "holds"] and not df.loc["P2_38", "holds"]
    df = theory.evaluate(compose(["experiment=case3", "hysteresis=fig1"])).set_index("key")
    assert df.loc["remark1", "holds"]
    df = theory.evaluate(compose(["experiment=case2", "delay.amplitude=0.5", "delay.omega=4"])).set_index("key")
    assert not df.loc["tau1", "holds"] and df.loc["tau1", "margin"] == pytest.approx(-1.0)


def test_theory_md_is_generated_by_the_code():
    committed = (ROOT / "reports" / "THEORY.md").read_text(encoding="utf-8")
    assert committed == theory.paper_cases_page(), "regenerate: it2exp-report theory --paper-cases --out reports/THEORY.md"


def test_cli_prints_markdown_and_refuses_bad_override(capsys):
    assert report_cli.main(["theory", "experiment=case2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# Theorem 1 check") and "does not cover" in out and "| (3) |" in out
    assert report_cli.main(["theory", "experiment=case1", "controller.rho=-1"]) == 2
    assert capsys.readouterr().err.startswith("it2exp-report theory: error: controller.rho:")
