# The arm of robot2dof.yaml in a vertical plane with gravity, F = -M^-1 (C qdot + g(q))
# (it2exp/plants/robot2dof.py gives the derivation). Same design as the horizontal arm
# (the paper's K_C corrected, K_O, theta_g(0), x0), except the initial theta_f below.
defaults:
  - robot2dof

name: robot2dof_vertical
params: {g: 9.81}
theta0:
  # Why not the paper's theta_f = 1: along one period of y_m = [sin t, sin t] the arm's F
  # has the mean (-10.27, 17.12) (gravity -9.54, 15.53 of it), so F - 1 has the RMS
  # (11.5, 16.4); on the horizontal arm it is (2.0, 2.4). theta_f is barely adapted within
  # 20 s (gamma1 C^T e is small under the high-gain observer), so this offset stays in the
  # loop: with theta_f = 1 the run diverges at 13.06 s (seed 0, it2; type1 10.08 s) and
  # 5 of 6 seeds of perturbation=small diverge between 12.5 and 16.9 s (type1: 3 of 6,
  # the others with late |e| ~ 80 rad). Every consequent set to that mean (a designer's
  # gravity-compensating prior from the nominal model; the fuzzy system then only has
  # to learn the RMS (2.2, 3.0) variation, as on the horizontal arm) keeps all 16 seeds of
  # perturbation=small and of replicas ok for it2 and type1 (late |e| ~ 0.4 rad, as K_C's
  # slow channel s^2+5s+5 lets through), and still does at 0.75x and 1.5x this prior
  # (0.5x: 6 and 8 of 16 ok, it2 and type1). A consistent theta_g(0) = mean M^-1 made it
  # worse (1 of 6 ok: the paper's larger theta_g keeps the loop gain low), and so did K_C
  # with s^2+20s+20 on joint 2 (all diverge by 5.6 s), so both stay as on the horizontal arm.
  f:
    - [-10.27, -10.27, -10.27, -10.27, -10.27, -10.27, -10.27]
    - [17.12, 17.12, 17.12, 17.12, 17.12, 17.12, 17.12]
