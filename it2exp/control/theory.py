"""Theorem 1 check: does the guarantee of Sec. 4 cover a configured example?

For the gains and parameters of a composed config, every sufficient condition that
Section 4 states or that the proof of Theorem 1 needs is evaluated and labelled with
its equation number: Hurwitz-ness of A − BK_Cᵀ and A − K_OCᵀ (13), (29); P₁ > 0 (13);
R⁻¹ ≥ 2ρ²I (Definition 2) and what the proof needs of R instead; the solvability of (38)
with P₂ > 0 and its residual; P₂B = C and the SPR property it requires (14); the delay
bounds (2)–(3); Q₁, Q₂ − 2(γ + γ/(1 − τ₁))I > 0 (60)–(61); Assumptions 1 and 2; Remark 1.

Each condition is a row (key, condition, equation, holds, margin, required, detail).
The margin is signed: ≥ 0 (> 0 for a strict inequality) where the condition holds,
negative where it fails, and its size says by how much (a smallest eigenvalue, minus a
residual norm, 1 − τ₁, ...). ``required`` is False for a row the proof does not use
(Remark 1's c > B₁). The last row, ``theorem1``, holds iff every required row holds.

The computation (`conditions`, `evaluate`, `summary`) is separate from the rendering
(`to_markdown`, `theory_page`, `paper_cases_page`); the command line is the report's:
``it2exp-report theory [overrides...]`` prints the page of one config,
``it2exp-report theory --paper-cases --out reports/THEORY.md`` writes the page of the
paper's three cases (`make reproduce` does).

References
----------
.. [1] S. H. Mousavi, B. Ranjbar-Sahraei, N. Noroozi, "Output feedback controller for
   hysteretic time-delayed MIMO nonlinear systems: an H∞-based indirect adaptive interval
   type-2 fuzzy approach", Sections 2 and 4 (Assumptions 1–5, (13)–(14), (38), (54)–(61)).
.. [2] H. K. Khalil, *Nonlinear Systems*, 3rd ed., Lemma 6.3 (Kalman–Yakubovich–Popov):
   P > 0 with AᵀP + PA < 0 and PB = C exists iff Cᵀ(sI − A)⁻¹B is strictly positive real.
.. [3] reports/ERRATA.md, items 4–6, 8d and 10.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from .design import lyapunov, observer_riccati, spr_residual

COLUMNS = ("key", "condition", "equation", "holds", "margin", "required", "detail")
RTOL = 1e-9  # relative tolerance of an equality or a non-strict inequality


@dataclass(frozen=True)
class Condition:
    """One sufficient condition: its verdict and signed margin (see the module docstring)."""

    key: str
    condition: str
    equation: str
    holds: bool
    margin: float
    detail: str
    required: bool = True

    def row(self) -> dict:
        return {name: getattr(self, name) for name in COLUMNS}


def _sym_min_eig(M: np.ndarray) -> float:
    M = np.asarray(M, dtype=float)
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())


def _fmt(x: float) -> str:
    return f"{x:.4g}"


# ---------------------------------------------------------------------------------------
# Linear conditions: gains, P₁, R, (38), (14)
# ---------------------------------------------------------------------------------------
def hurwitz_condition(key: str, name: str, M: np.ndarray, equation: str) -> Condition:
    """M is Hurwitz; margin = −max Re λ(M) (the stability margin, > 0 iff Hurwitz)."""
    eig = np.linalg.eigvals(np.asarray(M, dtype=float))
    margin = float(-eig.real.max())
    shown = ", ".join(f"{z.real:+.4g}{z.imag:+.4g}j" for z in sorted(eig, key=lambda z: -z.real))
    return Condition(key, f"{name} is Hurwitz", equation, margin > 0, margin,
                     f"eigenvalues {shown}; margin = −max Re λ")


def linear_conditions(A, B, C, K_C, K_O, Q1, Q2, R, rho: float, *, P1=None, P1_residual=None,
                      rtol: float = RTOL) -> list[Condition]:
    """The conditions of (13), (14), (29), (38), Definition 2 and (59)–(60) on the gains.

    Parameters
    ----------
    A, B, C : ndarray
        The block structure of (10), shapes (n, n), (n, m), (n, m).
    K_C, K_O : ndarray
        Controller and observer gains (n, m) of (13) and (29).
    Q1, Q2 : ndarray
        The (n, n) weights of (13) and of (14)/(38).
    R : ndarray
        The (m, m) weight of u_inf = −R⁻¹Cᵀe (41).
    rho : float
        The attenuation level ρ of (38) and (48).
    P1, P1_residual : ndarray, float, optional
        A solution of (13) already computed (e.g. by `it2exp.experiment.design`) and its
        residual; solved with `it2exp.control.design.lyapunov` when omitted.
    rtol : float
        Relative tolerance of the equalities and non-strict inequalities.

    Returns
    -------
    list of Condition

    References
    ----------
    Mousavi et al., (13), (14), (29), (38), Definition 2, (59)–(60); Khalil, Lemma 6.3.
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    K_C, K_O, Q1, Q2, R = (np.asarray(M, dtype=float) for M in (K_C, K_O, Q1, Q2, R))
    n, m = B.shape
    I_m = np.eye(m)
    A_c = A - B @ K_C.T  # (13)
    A_o = A - K_O @ C.T  # (14), (29)
    out = [hurwitz_condition("hurwitz_c", "A − B K_Cᵀ", A_c, "(13)"),
           hurwitz_condition("hurwitz_o", "A − K_O Cᵀ", A_o, "(14), (29)")]

    # (13): P₁ = P₁ᵀ > 0 with (A − BK_Cᵀ)ᵀP₁ + P₁(A − BK_Cᵀ) = −Q₁
    if P1 is None:
        sol = lyapunov(A_c, Q1)
        P1, P1_residual = sol.P, sol.residual
    lam = _sym_min_eig(P1)
    out.append(Condition("P1", "(13) has a solution P₁ = P₁ᵀ > 0 for Q₁", "(13)", lam > 0, lam,
                         f"λ_min(P₁) = {_fmt(lam)}, λ_min(Q₁) = {_fmt(_sym_min_eig(Q1))}, "
                         f"residual ‖·‖_F = {P1_residual:.2g}"))

    R_inv = np.linalg.inv(R)
    # Definition 2 as printed: R⁻¹ ≥ 2ρ²I
    lam = _sym_min_eig(R_inv - 2 * rho**2 * I_m)
    tol = rtol * max(1.0, float(np.abs(R_inv).max()))
    out.append(Condition("def2_printed", "R⁻¹ ≥ 2ρ²I (as printed)", "Definition 2", lam >= -tol, lam,
                         f"λ_min(R⁻¹ − 2ρ²I) = {_fmt(lam)} with R⁻¹ = diag{np.round(np.diag(R_inv), 6).tolist()}, "
                         f"2ρ² = {_fmt(2 * rho**2)}. Implies neither of the next two rows (errata 10a)"))
    # (59)–(60): −eᵀC R⁻¹ Cᵀe from u_inf (41) must cover the +eᵀCCᵀe/(2ρ²) of the completed square
    D = R_inv - I_m / (2 * rho**2)
    lam = _sym_min_eig(D)
    out.append(Condition("R_completion", "R⁻¹ ≥ I/(2ρ²): u_inf covers the H∞ square", "(41), (59)–(60)",
                         lam >= -tol, lam,
                         f"λ_min(R⁻¹ − I/(2ρ²)) = {_fmt(lam)}; the step (59)→(60) with P₂ of (14) "
                         "drops −eᵀC(R⁻¹ − I/(2ρ²))Cᵀe, which needs this ≥ 0 (errata 10a)"))
    # (38) is linear in P₂ (errata 5): a Lyapunov equation with weight W
    W = Q2 - 2 * C @ D @ C.T
    lam = _sym_min_eig(W)
    out.append(Condition("W38", "weight of (38) Q₂ − 2C(R⁻¹ − I/(2ρ²))Cᵀ > 0", "(38)", lam > 0, lam,
                         f"λ_min = {_fmt(lam)}; with A − K_OCᵀ Hurwitz it makes P₂ > 0 (sufficient)"))
    sol2 = observer_riccati(A_o, C, Q2, R, rho)  # (38)
    P2 = sol2.P
    lam = _sym_min_eig(P2)
    out.append(Condition("P2_38", "(38) has a solution P₂ = P₂ᵀ > 0", "(38), Definition 2", lam > 0, lam,
                         f"λ_min(P₂) = {_fmt(lam)}, residual of (38) ‖·‖_F = {sol2.residual:.2g} "
                         f"(relative {sol2.residual / max(1.0, float(np.linalg.norm(W))):.2g})"))
    # (14), first line, and (38) with one P₂ and one Q₂ need the C-term of (38) to vanish
    term = float(np.linalg.norm(2 * C @ D @ C.T))
    out.append(Condition("P2_14_38", "P₂ of (38) also solves the Lyapunov equation of (14)", "(14), (38)",
                         term <= tol, 0.0 - term,
                         f"‖2C(R⁻¹ − I/(2ρ²))Cᵀ‖_F = {_fmt(term)}: zero iff R = 2ρ²I (Sec. 5.1's choice)"))
    # (14), second line
    res = spr_residual(P2, B, C)
    out.append(Condition("P2B_C", "P₂B = C", "(14)", res <= rtol * max(1.0, float(np.linalg.norm(C))), -res,
                         f"‖P₂B − C‖_F = {_fmt(res)} for the P₂ of (38) (errata 4)"))
    out.append(spr_condition(A_o, B, C, rtol=rtol))
    return out


def spr_condition(A_o, B, C, *, rtol: float = RTOL, n_freq: int = 4000) -> Condition:
    """[A − K_OCᵀ, B, C] strictly positive real, without which no P₂ > 0 gives (14).

    By the KYP lemma a P₂ > 0 with (A_o)ᵀP₂ + P₂A_o < 0 and P₂B = C exists iff
    H(s) = Cᵀ(sI − A_o)⁻¹B is SPR. Checked as: A_o Hurwitz, CᵀB + BᵀC > 0 (P₂B = C
    forces CᵀB = BᵀP₂B > 0, i.e. relative degree one), and H(jω) + H(jω)ᴴ > 0 on a
    log grid of ω plus ω = 0. Margin: min over the grid of λ_min(H + Hᴴ)/2, or
    λ_min(sym CᵀB) when that is the one that fails (≤ 0).

    References
    ----------
    Mousavi et al., Assumption 3 and (14); Khalil, *Nonlinear Systems*, Lemma 6.3.
    """
    A_o, B, C = (np.asarray(M, dtype=float) for M in (A_o, B, C))
    n = A_o.shape[0]
    eig = np.linalg.eigvals(A_o)
    scale = max(1.0, float(np.abs(eig).max()))
    omegas = np.concatenate([[0.0], np.logspace(-4, 4, n_freq) * scale])
    mins = np.empty(omegas.size)
    for k, w in enumerate(omegas):
        H = C.T @ np.linalg.solve(1j * w * np.eye(n) - A_o, B.astype(complex))
        mins[k] = float(np.linalg.eigvalsh(0.5 * (H + H.conj().T)).min())
    hf = _sym_min_eig(C.T @ B)
    grid_min = float(mins.min())
    hurwitz = bool(np.all(eig.real < 0))
    holds = hurwitz and hf > rtol and grid_min > 0
    margin = grid_min if grid_min <= 0 or hf > rtol else hf
    w_at = omegas[int(np.argmin(mins))]
    why = (" (CᵀB = 0: relative degree ≥ 2, so no K_O and no Q₂ makes (14) hold; KYP lemma)" if hf <= rtol
           else "; KYP lemma")
    return Condition("SPR", "[A − K_OCᵀ, B, C] strictly positive real (some P₂ > 0 meets (14))",
                     "(14), Assumption 3", holds, margin,
                     f"min_ω λ_min(Re H(jω)) = {_fmt(grid_min)} at ω = {_fmt(w_at)}; λ_min(CᵀB) = {_fmt(hf)}{why}")


# ---------------------------------------------------------------------------------------
# The delay: (2), (3)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DelayBounds:
    """τ₀ = sup τ (2), the smallest value of τ, and τ₁ = sup τ̇ (3), with how they follow."""

    tau0: float
    tau_min: float
    tau1: float
    formula: str


def delay_bounds(delay) -> DelayBounds:
    """Bounds (2)–(3) of a delay object of `it2exp.delay`, in closed form.

    τ(t) = a sin ωt made non-negative by the policy ``abs`` (|a sin ωt|) or ``clip``
    (max(a sin ωt, 0)) (errata 6): τ ∈ [0, |a|] and τ̇ ∈ {±aω cos ωt, 0} (one-sided
    derivatives at the kinks), so sup τ̇ = |aω|, the same as for the printed a sin ωt.
    A constant delay has τ̇ = 0; no delay has τ ≡ 0.

    References
    ----------
    Mousavi et al., (2)–(3) and Sec. 5.2, τ(t) = 0.04 sin t; reports/ERRATA.md item 6.
    """
    from ..delay import ConstantDelay, NoDelay, SinusoidalDelay

    if isinstance(delay, NoDelay):
        return DelayBounds(0.0, 0.0, 0.0, "no delay: τ ≡ 0")
    if isinstance(delay, ConstantDelay):
        tau = delay.max_delay
        return DelayBounds(tau, tau, 0.0, f"constant τ = {_fmt(tau)}: τ̇ = 0")
    if isinstance(delay, SinusoidalDelay):
        a, w = float(delay.amplitude), float(delay.omega)
        policy = "|a sin ωt|" if delay.negative == "abs" else "max(a sin ωt, 0)"
        tau1 = abs(a * w)
        return DelayBounds(abs(a), 0.0, tau1,
                           f"τ = {policy}, a = {_fmt(a)}, ω = {_fmt(w)}: sup τ̇ = |aω| = {_fmt(tau1)}")
    raise TypeError(f"delay_bounds: unknown delay type {type(delay).__name__}")


def delay_conditions(bounds: DelayBounds) -> list[Condition]:
    """τ ∈ [0, τ₀] (2) and τ̇ ≤ τ₁ < 1 (3); margins min τ and 1 − τ₁."""
    return [
        Condition("tau0", "0 ≤ τ(t) ≤ τ₀ (a delay, not a lead)", "(2)", bounds.tau_min >= 0, bounds.tau_min,
                  f"τ₀ = {_fmt(bounds.tau0)}, min τ = {_fmt(bounds.tau_min)} as configured; the printed "
                  "τ = 0.04 sin t has min −0.04 (errata 6)"),
        Condition("tau1", "τ̇(t) ≤ τ₁ < 1", "(3)", bounds.tau1 < 1, 1.0 - bounds.tau1,
                  f"τ₁ = {_fmt(bounds.tau1)} ({bounds.formula}); margin = 1 − τ₁"),
    ]


# ---------------------------------------------------------------------------------------
# (60)–(61): Q_i − 2(γ + γ/(1 − τ₁))I > 0
# ---------------------------------------------------------------------------------------
def gamma_star(Q: np.ndarray, tau1: float) -> float:
    """The supremum γ* of the γ > 0 with Q − 2(γ + γ/(1 − τ₁))I > 0 (0 if there is none).

    From V̇ of (56) with (58): −½êᵀQ₁ê + (γ + γ/(1 − τ₁))‖ê‖² = −½êᵀ[Q₁ − 2(γ + γ/(1 − τ₁))I]ê,
    so γ* = λ_min(Q)/(2(1 + 1/(1 − τ₁))). The printed (60) drops the 2 (errata 10b); its γ*
    is twice this one.

    References
    ----------
    Mousavi et al., (54), (56), (58)–(61).
    """
    lam = _sym_min_eig(Q)
    if not tau1 < 1 or lam <= 0:
        return 0.0
    return lam / (2.0 * (1.0 + 1.0 / (1.0 - tau1)))


def krasovskii_conditions(Q1, Q2, tau1: float, gamma: float | None = None) -> list[Condition]:
    """Q₁, Q₂ − 2(γ + γ/(1 − τ₁))I > 0 of (60)–(61), Q'₁, Q'₂ > 0 in (61) and (48).

    The proof's γ of (58) is a free constant (the paper gives none): with ``gamma=None``
    the row holds iff some γ > 0 works, and its margin is γ*; with a ``gamma`` the
    margin is λ_min(Q) − 2γ(1 + 1/(1 − τ₁)). τ₁ ≥ 1 leaves γ/(1 − τ₁) of (54) undefined
    or negative: fails with margin −inf.
    """
    out = []
    for key, name, Q in (("Q1_60", "Q₁", Q1), ("Q2_60", "Q₂", Q2)):
        lam = _sym_min_eig(Q)
        g_star = gamma_star(Q, tau1)
        if not tau1 < 1:
            margin, detail = -math.inf, f"τ₁ = {_fmt(tau1)} ≥ 1: the functional of (54) is not defined"
        elif gamma is None:
            margin = g_star
            detail = (f"holds for every γ < γ* = {_fmt(g_star)} (λ_min({name}) = {_fmt(lam)}, τ₁ = {_fmt(tau1)}); "
                      f"γ is free in (58) and θ̂₀ adapts to θ₀* = 4(α² + β²)/γ. Printed (60) without the "
                      f"factor 2: γ* = {_fmt(2 * g_star)}")
        else:
            margin = lam - 2.0 * gamma * (1.0 + 1.0 / (1.0 - tau1))
            detail = f"γ = {_fmt(gamma)}: λ_min({name} − 2(γ + γ/(1 − τ₁))I) = {_fmt(margin)}; γ* = {_fmt(g_star)}"
        out.append(Condition(key, f"{name} − 2(γ + γ/(1 − τ₁))I > 0", "(60)–(61)", margin > 0, margin, detail))
    return out


# ---------------------------------------------------------------------------------------
# Assumptions 1 and 2 (sampled evidence), Remark 1
# ---------------------------------------------------------------------------------------
def _directions(n: int, count: int = 64, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = np.concatenate([np.eye(n), rng.standard_normal((count, n))])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def input_gain_condition(G: Callable[[np.ndarray], np.ndarray], n: int,
                         scales: Sequence[float] = (0.0, 1.0, 10.0, 100.0)) -> Condition:
    """Assumption 1: G(x) invertible; margin min σ_min(G(x)) over sampled states s·v.

    Sampled evidence, not a proof: states s·v for unit directions v (the axes and 64
    seeded random ones) and the given scales s.
    """
    X = np.concatenate([s * _directions(n) for s in scales])
    sv = np.linalg.svd(np.asarray(G(X), dtype=float), compute_uv=False)
    margin = float(sv[..., -1].min())
    return Condition("assumption1", "G(x) invertible", "Assumption 1", margin > 0, margin,
                     f"min σ_min(G(x)) = {_fmt(margin)} over {X.shape[0]} sampled states with ‖x‖ ≤ {_fmt(max(scales))}")


def growth_condition(F2: Callable[[np.ndarray, np.ndarray], np.ndarray] | None, n: int,
                     scales: tuple[float, float] = (1.0, 100.0), rtol: float = 1e-6) -> Condition:
    """Assumption 2 (12): ‖F₂(x, x_τ)‖ ≤ α‖x‖ + β‖x_τ‖ with constants α, β.

    κ(s) = max_v ‖F₂(s·v)‖/s over unit directions v of (x, x_τ) ∈ R²ⁿ is a lower bound
    on max(α, β) at the scale s. A linear F₂ has κ constant, a bounded one κ → 0, and a
    drift quadratic in the velocities (the arm's Coriolis terms) κ ∝ s: no α, β then bound
    F₂ globally. Margin 1 − κ(s₂)/κ(s₁) (≥ 0: no growth seen). Sampled evidence, not a proof.
    ``F2=None`` is no delayed term (F₂ ≡ 0): holds with α = β = 0.

    References
    ----------
    Mousavi et al., Assumption 2, (12), (57).
    """
    if F2 is None:
        return Condition("assumption2", "‖F₂‖ ≤ α‖x(t)‖ + β‖x(t − τ)‖", "Assumption 2, (12)", True, 1.0,
                         "no delayed term: F₂ ≡ 0, α = β = 0")
    V = _directions(2 * n, count=256)
    kappa = []
    for s in scales:
        Z = s * V
        values = np.asarray(F2(Z[:, :n], Z[:, n:]), dtype=float)
        kappa.append(float(np.linalg.norm(values, axis=1).max() / s))
    k1, k2 = kappa
    ratio = 0.0 if k2 == 0 else (math.inf if k1 == 0 else k2 / k1)
    margin = 1.0 - ratio
    return Condition("assumption2", "‖F₂‖ ≤ α‖x(t)‖ + β‖x(t − τ)‖", "Assumption 2, (12)", margin >= -rtol, margin,
                     f"κ({_fmt(scales[0])}) = {_fmt(k1)}, κ({_fmt(scales[1])}) = {_fmt(k2)} (lower bounds on max(α, β) "
                     "for ‖(x, x_τ)‖ = s); growing κ: no global α, β, so at best a semi-global result (errata 10c)")


def hysteresis_condition(backlash) -> Condition:
    """Remark 1: c > 0 and c > B₁ for the backlash model (4); margin min(c, c − B₁).

    Not required by the proof: (49)–(50) give z(u) bounded for any α > 0, which is all
    d' = d − G'Z(u) of (51) needs (errata 7).
    """
    if backlash is None:
        return Condition("remark1", "c > 0 and c > B₁", "Remark 1, (4)", True, math.inf,
                         "no hysteresis configured", required=False)
    c, b1, alpha = float(backlash.c), float(backlash.b1), float(backlash.alpha)
    margin = min(c, c - b1)
    return Condition("remark1", "c > 0 and c > B₁", "Remark 1, (4)", margin > 0, margin,
                     f"α = {_fmt(alpha)}, c = {_fmt(c)}, B₁ = {_fmt(b1)}; not needed by the proof: z stays bounded "
                     f"((49)–(50), limits ±(c − B₁)/α = ±{_fmt(abs(c - b1) / alpha)}) (errata 7)", required=False)


# ---------------------------------------------------------------------------------------
# Assembly
# ---------------------------------------------------------------------------------------
def summary(conditions: Iterable[Condition]) -> Condition:
    """The row ``theorem1``: holds iff every required condition holds."""
    conditions = list(conditions)
    failed = [c.key for c in conditions if c.required and not c.holds]
    detail = "every required condition holds" if not failed else "fails: " + ", ".join(failed)
    return Condition("theorem1", "Theorem 1's hypotheses (all required rows)", "Theorem 1", not failed,
                     math.nan, detail)


def to_frame(conditions: Iterable[Condition], with_summary: bool = True) -> pd.DataFrame:
    """The tidy table: one row per condition (COLUMNS), plus the summary row."""
    conditions = list(conditions)
    if with_summary:
        conditions.append(summary(conditions))
    return pd.DataFrame([c.row() for c in conditions], columns=list(COLUMNS))


def conditions(cfg, gamma: float | None = None) -> list[Condition]:
    """Every condition for a composed config (see `evaluate`); ConfigError for a controller
    other than IAIT2F, the law Theorem 1 is about."""
    from ..config import ConfigError
    from ..experiment import design

    if cfg.controller.kind != "iait2f":
        raise ConfigError("controller.kind", f"Theorem 1 is about the IAIT2F law, got {cfg.controller.kind}")

    d = design(cfg)  # validates cfg and computes K_C, K_O, P₁ (13) as the runs use them
    ctl, c = d.controller, cfg.controller
    n, m = d.plant.n, d.plant.m
    Q1 = c.Q1_scale * np.eye(n)  # (13), errata 8d
    Q2 = c.Q2_scale * np.eye(n)  # (14), (38), errata 8d
    R = np.linalg.inv(ctl.R_inv)  # (41): the R that design built and the law uses
    out = linear_conditions(ctl.A, ctl.B, ctl.C, ctl.K_C, ctl.K_O, Q1, Q2, R, c.rho,
                            P1=ctl.P1, P1_residual=d.report["lyapunov_P1_residual"])
    bounds = delay_bounds(d.delay)
    out += delay_conditions(bounds)
    out += krasovskii_conditions(Q1, Q2, bounds.tau1, gamma)
    plant = d.plant
    out.append(input_gain_condition(plant.input_gain, n))
    channels = list(d.delayed_channels)
    F2 = None
    if channels and bounds.tau0 > 0:
        def F2(x, x_tau):  # (10)–(11): what the delay adds to F, f_i(x(t − τ)) − f_i(x(t)), i delayed
            out_ = np.zeros((x.shape[0], m))
            out_[:, channels] = plant.drift(x_tau)[:, channels] - plant.drift(x)[:, channels]
            return out_
    out.append(growth_condition(F2, n))
    out.append(hysteresis_condition(d.backlash))
    return out


def evaluate(cfg, gamma: float | None = None) -> pd.DataFrame:
    """The Theorem-1 table of a composed config.

    Parameters
    ----------
    cfg : DictConfig
        A composed config (`it2exp.compose.compose`); validated by `it2exp.experiment.design`.
    gamma : float, optional
        The proof's γ of (58) for (60)–(61); None reports γ* instead (the paper gives none).

    Returns
    -------
    pandas.DataFrame
        Columns COLUMNS, one row per condition, the last the summary ``theorem1``.

    References
    ----------
    Mousavi et al., Theorem 1 and its proof, (13)–(14), (38), (54)–(61).
    """
    return to_frame(conditions(cfg, gamma))


# ---------------------------------------------------------------------------------------
# Rendering (markdown)
# ---------------------------------------------------------------------------------------
def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _margin(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def to_markdown(df: pd.DataFrame) -> str:
    """A markdown table of one `evaluate` frame (verdict ✓/✗, margin, detail)."""
    lines = ["| condition | equation | holds | margin | detail |", "|---|---|---|---|---|"]
    for r in df.itertuples(index=False):
        verdict = ("holds" if r.holds else "**fails**") + ("" if r.required else " (not required)")
        lines.append(f"| {_cell(r.condition)} | {_cell(r.equation)} | {verdict} | {_margin(r.margin)} | {_cell(r.detail)} |")
    return "\n".join(lines) + "\n"


NOTES = """\
Reading the table: the margin is signed, ≥ 0 (> 0 for a strict inequality) where the
condition holds and negative where it fails; its size is by how much (a smallest
eigenvalue, minus a residual norm, 1 − τ₁, γ*). "Not required" rows are hypotheses the
proof does not use. Constants the paper leaves open: Q₁ = `controller.Q1_scale`·I and
Q₂ = `controller.Q2_scale`·I (errata 8d, identity by default); γ of (58) is free, so
(60)–(61) is reported as "holds for γ < γ*" with γ*. Assumptions 1 and 2 are checked on
sampled states (evidence, not proof). (60) is evaluated with the factor 2 the derivation
gives (errata 10b).

Not checkable from parameters, and not covered by any row:
- (58)→(60): u_a = −Cᵀe‖Y_m‖ (42) contributes −‖Cᵀe‖²‖Y_m‖, which does not dominate the
  +‖Cᵀe‖‖Y_m‖ of (58) while ‖Cᵀe‖ < 1, so (61) does not follow for any parameter set
  (errata 10d).
- (63) ⇒ ê, e ∈ L² needs (ω − d) ∈ L²; the approximation error ω of (33) along a
  trajectory is not known in advance.
"""


def theory_page(cfg, title: str = "Theorem 1 check", gamma: float | None = None) -> str:
    """The markdown page of one config: verdict line, table, notes."""
    df = evaluate(cfg, gamma)
    verdict = df.iloc[-1]
    head = (f"# {title}\n\n**Verdict:** Theorem 1's guarantee "
            f"{'covers' if verdict.holds else 'does not cover'} this configuration ({verdict.detail}).\n\n")
    return head + to_markdown(df) + "\n" + NOTES


PAPER_CASES = {"case 1": ["experiment=case1"], "case 2": ["experiment=case2"], "case 3": ["experiment=case3"]}


def cases_page(frames: Mapping[str, pd.DataFrame], command: str, preamble: str = "") -> str:
    """The page of several configs: an overview (verdict and margin per case), then each table."""
    names = list(frames)
    first = frames[names[0]]
    lines = ["# Theorem 1 check: does the guarantee cover the paper's examples?", "",
             f"Generated by `{command}` (it2exp/control/theory.py); do not edit by hand.",
             preamble, ""]
    verdicts = {k: df.iloc[-1] for k, df in frames.items()}
    for k in names:
        v = verdicts[k]
        lines.append(f"- **{k}:** {'covered' if v.holds else 'not covered'} ({v.detail}).")
    lines += ["", "## Overview (verdict, margin)", "",
              "| condition | equation | " + " | ".join(names) + " |",
              "|---|---|" + "---|" * len(names)]
    for i, r in enumerate(first.itertuples(index=False)):
        cells = []
        for k in names:
            row = frames[k].iloc[i]
            assert row.key == r.key
            cells.append(("✓" if row.holds else "✗") + (f" {_margin(row.margin)}" if _margin(row.margin) else ""))
        lines.append(f"| {_cell(r.condition)}{'' if r.required else ' (not required)'} | {_cell(r.equation)} | "
                     + " | ".join(cells) + " |")
    lines += ["", NOTES]
    for k in names:
        lines += [f"## {k}", "", to_markdown(frames[k])]
    return "\n".join(lines)


def paper_cases_page(overrides: Sequence[str] = (), config_dirs: Sequence = ()) -> str:
    """reports/THEORY.md: the paper's three cases (default approximator and controller)."""
    from ..compose import compose

    cfgs = {name: compose([*case, *overrides], config_dirs) for name, case in PAPER_CASES.items()}
    frames = {name: evaluate(cfg) for name, cfg in cfgs.items()}
    command = "it2exp-report theory --paper-cases --out reports/THEORY.md" + "".join(f" {o}" for o in overrides)
    c = {name: cfg.controller for name, cfg in cfgs.items()}
    settings = {f"approximator={cfg.approximator.kind}, controller={cfg.controller.kind}: ρ = {c[n].rho:g}, "
                f"R = {c[n].R_scale:g}ρ²I, Q₁ = {c[n].Q1_scale:g}·I, Q₂ = {c[n].Q2_scale:g}·I" for n, cfg in cfgs.items()}
    preamble = (f"Each case is `conf/experiment/<case>.yaml` with {'; '.join(sorted(settings))}. Equation numbers "
                "are the paper's; errata items are those of [ERRATA.md](ERRATA.md).")
    return cases_page(frames, command, preamble)
