# Sliding mode with a boundary layer and no model (Slotine & Li 1991, Sect. 7.2):
# u = -K_D s - K sat(s / phi), s = dq~ + Lambda q~; gains in controller.sliding_mode
# (it2exp/control/laws.py: sliding_mode_law).
defaults:
  - override /approximator@_global_.approximator: none
kind: sliding_mode
