# @package _global_
# Replicas for `make reproduce`: x(0) = plant.x0 + 1e-12 N(0, I), drawn per seed from the
# run's own `x0` stream (it2exp.experiment.draw_scenario), so every seed is a replica whose
# initial state moved by a last-bit amount (the observer still starts at plant.xhat0).
# A stable cell gives the same numbers for every replica; an erratic one (a loop on the
# edge of divergence) shows its spread, which is what another CPU's last bits make of it.
plant:
  x0_noise_std: 1.0e-12
