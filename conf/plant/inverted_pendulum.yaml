# Wang's (1994) inverted pendulum on a cart: SISO, m = 1, r = 2, x = [theta, theta_dot].
# Its defaults list selects its own one-channel reference (reference/pendulum.yaml); the
# override sits here, in the plant file, because the reference's length is the plant's m
# (a command-line reference=... still wins).
defaults:
  - override /reference@_global_.reference: pendulum

name: inverted_pendulum
params: {g: 9.8, mc: 1.0, m: 0.1, l: 0.5}
x0: [0.2, 0.0]
# The observer starts at the measured y(0) with zero velocity, as the arm's xhat0 does
# (x0's positions, zero velocities). From xhat0 = 0 the initial output error 0.2 rad times
# the H-infinity gain R^-1 = 1/(2 rho^2) = 312 gives |u| ~ 3e3 N in the first second, the
# pendulum swings over (|e| up to 24 rad) and 6 of 6 seeds of perturbation=small diverged
# (1.4-11 s); the one ok seed 0 ended with late |e| 2.3 rad.
xhat0: [0.2, 0.0]
gains:
  # The upright pendulum is open-loop unstable: df/dtheta(0) = g / (l (4/3 - m/(mc+m)))
  # = 15.8 s^-2, and theta_f (7 rules over [-3, 3], sigma 2) is nearly constant on
  # |theta| < 0.3, so that linear drift is left to K_C. Poles (-2, -3) give the stiffness
  # 6 < 15.8; (-6, -8) give 48, 3x the drift. (-4, -5) and (-5, -6) also hold all 16 seeds
  # (late |e| 0.053, 0.047 rad vs 0.037 for (-6, -8)).
  controller_poles: [[-6.0, -8.0]]
  observer_poles: [[-20.0, -25.0]]
theta0:
  # theta_g(0) = g(0) = 1/((mc+m) l (4/3 - m/(mc+m))) = 1.46, the nominal input gain
  # (the default 1 under-estimates it). With the two changes above and theta_g = 1, it2
  # holds 16 of 16 seeds but type1 blows up on one (late |e| 3.6e3 rad); with 1.46 both
  # hold 16 of 16.
  g: [[[1.46, 1.46, 1.46, 1.46, 1.46, 1.46, 1.46]]]
