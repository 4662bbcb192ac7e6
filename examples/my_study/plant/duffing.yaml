# The Duffing oscillator of duffing.py (its module on PYTHONPATH, e.g. PYTHONPATH=my_study).
# One output, so the one-channel reference of conf/ (y_m = (pi/30) sin t).
defaults:
  - override /reference@_global_.reference: pendulum

name: duffing
_target_: duffing.Duffing
params: {delta: 0.2, alpha: 1.0, beta: 0.5, b: 1.0}
x0: [0.2, 0.0]
xhat0: [0.2, 0.0]
gains:
  controller_poles: [[-4.0, -5.0]]
  observer_poles: [[-20.0, -25.0]]
