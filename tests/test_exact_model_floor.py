"""The exact-model floor of reports/FINDINGS.md §1, against its closed form.

With the model exact and x̂ = x, the law leaves each joint's tracking error on the K_C
dynamics e'' + k₁e' + k₀e = 0 (13). Integrating once over [0, ∞), [ė + k₁e]₀^∞ + k₀∫e dt = 0,
so ∫e dt = (ė(0) + k₁e(0))/k₀, which is ∫|e| dt only if e keeps its sign.

Oracles (none from the code under test): k₀, k₁ from the characteristic polynomial of
A − BK_Cᵀ with the composed config's K_C and A, B built here as integrator chains; e(0), ė(0)
from the configured x(0) and reference; e(t) = exp(Mt) as scipy computes it, for the sign
and for ∫|e| by quadrature. The simulations that realise the K_C dynamics (computed torque
on the state; the exact-model baseline started at x̂(0) = x(0)) must give the closed form up
to the trapezoid rule's leading error term; the loops FINDINGS quotes must give the numbers
it quotes, and FINDINGS §1 must quote them.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.linalg import block_diag, expm

from conftest import REPO
from it2exp.compose import compose
from it2exp.experiment import run_batch
from test_closed_loop import EXACT

CASE = ["experiment=case1"]
CHAIN = np.array([[0.0, 1.0], [0.0, 0.0]])  # x = [q₁, q̇₁, q₂, q̇₂], y = [q₁, q₂]: r = (2, 2)


def floor_terms(cfg) -> list[dict]:
    """Per joint: k₀, k₁ of A − BK_Cᵀ, e(0), ė(0) (e = y − y_m) and the closed form."""
    K_C = np.array(cfg.plant.gains.K_C, float)
    A, B = block_diag(CHAIN, CHAIN), block_diag([[0.0], [1.0]], [[0.0], [1.0]])
    closed = A - B @ K_C.T
    assert not closed[:2, 2:].any() and not closed[2:, :2].any()  # the joints do not couple
    x0, ref = np.array(cfg.plant.x0, float), cfg.reference
    joints = []
    for i in range(2):
        block = closed[2 * i:2 * i + 2, 2 * i:2 * i + 2]
        _, k1, k0 = np.poly(block)
        y_m0 = ref.offset[i] + ref.amplitude[i] * np.sin(ref.phase[i])
        dy_m0 = ref.amplitude[i] * ref.omega[i] * np.cos(ref.phase[i])
        e0, de0 = x0[2 * i] - y_m0, x0[2 * i + 1] - dy_m0
        joints.append(dict(k0=k0, k1=k1, e0=e0, de0=de0, block=block, closed=(de0 + k1 * e0) / k0))
    return joints


@pytest.fixture(scope="module")
def cfg():
    return compose(CASE)


@pytest.fixture(scope="module")
def joints(cfg):
    return floor_terms(cfg)


def error(joint, t: np.ndarray) -> np.ndarray:
    """e on the uniform grid t, stepped exactly: [e, ė](t + h) = exp(M h) [e, ė](t)."""
    step, state, out = expm(joint["block"] * (t[1] - t[0])), np.array([joint["e0"], joint["de0"]]), []
    for _ in t:
        out.append(state[0])
        state = step @ state
    return np.array(out)


def iae(overrides) -> np.ndarray:
    return run_batch(compose(CASE + overrides), [0])[0]["metrics"]["IAE"]


def test_the_case_1_terms_are_those_findings_states(joints):
    """K_C gives s² + 20s + 20 and s² + 5s + 5; x(0) = [1, 1, 0.5, 0] against y_m(0) = 0,
    ẏ_m(0) = 1 gives e = (1, 0.5), ė = (0, −1); the floors are 1.000 and 0.300, and without
    the velocity mismatch ė₂(0) = −1 joint 2's would be e₂(0)k₁/k₀ = 0.5."""
    terms = [[j["k1"], j["k0"], j["e0"], j["de0"]] for j in joints]
    np.testing.assert_allclose(terms, [[20, 20, 1, 0], [5, 5, 0.5, -1]], rtol=1e-12, atol=1e-12)
    assert [j["closed"] for j in joints] == pytest.approx([1.0, 0.3], abs=1e-12)
    assert joints[1]["e0"] * joints[1]["k1"] / joints[1]["k0"] == pytest.approx(0.5)


@pytest.mark.parametrize("i", [0, 1])
def test_the_error_keeps_its_sign_so_the_closed_form_is_the_iae(joints, i):
    """Both polynomials have real roots and e(t) does not cross zero (scipy's exp(Mh), a 1 ms
    grid to 40 s, where |e| < 1e-17), so ∫|e| dt = |∫e dt| and the closed form is the IAE
    (Simpson's rule on that grid)."""
    j = joints[i]
    assert np.isreal(np.roots([1, j["k1"], j["k0"]])).all()
    t = np.linspace(0, 40, 40001)
    e = error(j, t)
    assert (np.sign(j["e0"]) * e > 0).all() and abs(e[-1]) < 1e-17
    assert simpson(np.abs(e), x=t) == pytest.approx(j["closed"], rel=0, abs=1e-10)


@pytest.mark.parametrize("overrides", [
    ["controller=computed_torque", "controller.feedback=state"],
    ["controller=baseline", *EXACT, "plant.xhat0=${plant.x0}"],
], ids=["computed_torque-state", "exact_baseline-xhat0=x0"])
def test_a_loop_that_realises_the_k_c_dynamics_gives_the_closed_form(cfg, joints, overrides):
    """IAE over 20 s by the trapezoid rule (dt = 0.01) is the closed form plus the rule's
    leading error −dt²/12 · sign(e)·ė(0) (Euler–Maclaurin; 8.3e-6 on joint 2, 0 on joint 1);
    the rest (RK4, the O(dt⁴) term, the tail beyond 20 s) measured ≤ 3.1e-8."""
    dt = cfg.sim.dt
    expected = [j["closed"] - dt**2 / 12 * np.sign(j["e0"]) * j["de0"] for j in joints]
    np.testing.assert_allclose(iae(overrides), expected, rtol=0, atol=1e-7)


FINDINGS = (REPO / "reports" / "FINDINGS.md").read_text(encoding="utf-8")
SECTION_1 = FINDINGS[FINDINGS.index("## 1."):FINDINGS.index("## 2.")]
# FINDINGS §1's loops, case 1, each as the text quotes it (IAE₁ / IAE₂ to three decimals)
QUOTED = {
    "exact IAIT2F": ["approximator=it2", "controller=iait2f", *EXACT],
    "exact baseline": ["approximator=it2", "controller=baseline", *EXACT],
    "exact IAIT2F from x̂(0) = x(0)": ["approximator=it2", "controller=iait2f", *EXACT, "plant.xhat0=${plant.x0}"],
    "nominal=exact IAIT2F": ["approximator=it2", "controller=iait2f", "controller.nominal=exact"],
    "nominal=exact it2 baseline": ["approximator=it2", "controller=baseline", "controller.nominal=exact"],
    "nominal=exact type1 baseline": ["approximator=type1", "controller=baseline", "controller.nominal=exact"],
}


def test_findings_quotes_the_full_exact_model_command_and_the_floor(joints):
    assert f"`{' '.join(EXACT)}`" in SECTION_1
    for j, name in zip(joints, ("IAE₁", "IAE₂")):
        assert f"{name} = {j['closed']:.3f}" in SECTION_1


@pytest.mark.parametrize("name", QUOTED)
def test_findings_quotes_each_exact_model_loop_as_it_runs(name):
    value = iae(QUOTED[name])
    assert f"{value[0]:.3f} / {value[1]:.3f}" in SECTION_1, f"{name}: {value}"


def test_iait2f_beats_the_floor_on_joint_1_but_not_on_joint_2(joints):
    value = iae(QUOTED["exact IAIT2F"])
    assert value[0] < joints[0]["closed"] and value[1] > joints[1]["closed"]
