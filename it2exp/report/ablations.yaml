# What each ablation page says of its setting (it2exp/report/ablation.py), in the pages' order;
# the sweeps themselves are conf/experiment/ablation_<name>.yaml. key: the stored config key
# that holds the setting (default: the swept override); transform: how the setting is read
# from it (ablation.TRANSFORMS); varies: prefixes of keys that change with the setting.
reducer:
  title: Type reducer
  label: type reducer
  default: km
  categorical: true
  note: Only the IT2 approximator has a type reducer. KM and EIASC are exact (they compute the same centroid), so
    their rows should agree to rounding; Nie-Tan is a closed-form approximation.
delta:
  title: Footprint width δ
  label: uncertain-mean half-width δ
  paper: 0.5
  default: 0.5
  note: δ = 0 is the type-1 limit of the IT2 approximator (the same firing as type1, exactly). The paper's ±0.5
    displacement of the centres is δ = 0.5.
rules:
  title: Number of rules
  key: approximator.centres
  label: number of rules M
  paper: 7
  default: 7
  transform: n_rules
  varies: [plant.theta0.]
  note: "Centres linspace(−3, 3, M) on the diagonal layout. θ₀ needs M columns: θ_f = 1 and θ_g = the paper's
    7-entry vectors linearly interpolated from the centres −3…3 onto the M centres
    (conf/experiment/ablation_rules_m/m<M>.yaml), so M = 7 is exactly the paper's θ and the default run."
spread:
  title: Centre spread
  label: outermost centre s (7 centres on [−s, s])
  default: 3.0
  transform: spread
  note: The paper gives 7 rules but no centres (errata 8a); our default is −3…3.
sigma:
  title: σ convention
  label: σ = 2 read as
  paper: variance
  default: std
  categorical: true
  note: The paper writes "variance σ = 2" (errata 8b); our default reads σ = 2 as the standard deviation,
    `variance` uses a standard deviation of √2.
dt:
  title: Integration step dt
  label: dt [s]
  paper: 0.01
  default: 0.01
  note: RK4 with the control law evaluated at every stage; the paper's step is 0.01 s.
delay:
  title: Delay amplitude
  label: delay amplitude a in τ(t) = a sin t [s]
  paper: 0.04
  default: 0.04
  note: Case 2 (delay on f₂, no hysteresis), so the delay's effect is alone; `delay.negative=abs` (errata 6).
alpha:
  title: Hysteresis α
  label: α of (4)
  paper: 0.3
  default: 0.3
  note: Case 3 with c = B₁ = 1 as printed.
c:
  title: Hysteresis c
  label: c of (4)
  paper: 1.0
  default: 1.0
  note: "Case 3, α = 0.3, B₁ = 1: c > B₁ gives a real backlash (errata 7); c also scales the actuator's gain
    (ω ≈ c·v on long monotone strokes)."
b1:
  title: Hysteresis B₁
  label: B₁ of (4)
  paper: 1.0
  default: 1.0
  note: "Case 3, α = 0.3, c = 1: B₁ < c gives a real backlash."
