# Decentralised PD on each joint, no model: u = K_C^T (x_d - x_hat), i.e. the gains of
# plant.gains.K_C (the K_C poles for a unit-inertia joint); velocities from the observer (29)
# run as a linear differentiator (it2exp/control/laws.py: pd_law).
defaults:
  - override /approximator@_global_.approximator: none
kind: pd
