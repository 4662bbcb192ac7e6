# Computed torque: exact feedback linearisation with the nominal plant's F, G and the K_C
# poles, u = G(x_hat)^-1 (y_m^(r) + K_C^T e_hat - F(x_hat)); the floor of what a model buys
# (it2exp/control/laws.py: computed_torque_law).
defaults:
  - override /approximator@_global_.approximator: none
kind: computed_torque
