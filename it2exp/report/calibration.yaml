# The settings of the forensic calibration (it2exp/report/calibration.py), in the page's order.
# key: the stored config key of a run's setting (none: a reading of the traces, no run of its own);
# short: its name in the page's tables; label: its words; default: our default reading.
settings:
  spread: {key: approximator.centres, short: s, label: "centre spread s (7 centres on [−s, s], errata 8a)",
           default: 3.0}
  sigma_is: {key: approximator.sigma_is, short: σ as, label: σ = 2 read as (errata 8b), default: std}
  delta: {key: approximator.delta, short: δ, label: IT2 footprint half-width δ, default: 0.5}
  drift_sign: {key: errata.drift_sign, short: drift, label: drift sign (errata 3), default: eq64}
  adapt_sign: {key: errata.adapt_sign, short: adapt, label: adaptation sign (errata 2), default: derived}
  xhat0: {key: plant.xhat0, short: x̂(0), label: "x̂(0) (Sec. 5.1 prints [1, 0, 0.5, 0]; x(0) = [1, 1, 0.5, 0])",
          default: "[1, 0, 0.5, 0]"}
  kc: {key: errata.kc, short: K_C, label: K_C (errata 1), default: corrected}
  baseline: {key: controller.g_min, short: "[24]", label: type-1 baseline (errata 9 / 9b), default: "9"}
  iae: {key: null, short: IAE, label: Table 1's IAE read as, default: integral}
  iau: {key: null, short: IAU, label: Table 1's IAU read as, default: integral}
  start: {key: null, short: "from [s]", label: "window start [s]", default: 0.0}
  horizon: {key: null, short: "T [s]", label: "window end = horizon T [s]", default: 20.0}
# the grid of the calibration before the discrete readings: the rest at our defaults
continuous: {drift_sign: [eq64], adapt_sign: [derived], xhat0: ["[1, 0, 0.5, 0]"], kc: [corrected], baseline: ["9"],
             iae: [integral, mean], iau: [integral], start: [0.0]}
