# A belt (output 1, r_1 = 1) driving a sprung Duffing mass (output 2, r_2 = 2):
# m = 2, r = (1, 2), x = [v_belt, p_mass, p_mass_dot]. Constructed for this project.
# Its first-order channel needs dt = 0.005 under the paper's rho = 0.04 (conf/sim/fine.yaml).
defaults:
  - override /sim@_global_.sim: fine

name: belt_mass
params: {m_b: 2.0, b_b: 0.5, b_c: 0.8, m_s: 1.0, k: 4.0, k3: 1.0}
x0: [0.5, 0.5, 0.0]
# The observer starts at the measured y(0) (zero mass velocity), as the arm's xhat0 does.
xhat0: [0.5, 0.5, 0.0]
gains:
  controller_poles: [[-2.0], [-2.0, -3.0]]
  # Half the observer bandwidth of the first design (-20, -25). With that one the runs end
  # ok but do not track: the theta_g adaptation (45) bursts (||Theta_2|| runs into D2 = 1e3
  # within 2 s) on most seeds, late |e| up to 73 (it2) / 29 (type1) over 16 seeds of
  # perturbation=small (with xhat0 = 0 as well: seed 0 late |e| 28). A pole scan with the
  # xhat0 above, 16 seeds each, worst late |e| it2 / type1: -5: 0.37 / 0.64, -8: 0.10 / 4.4,
  # -10: 0.090 / 0.19, -12: 0.093 / 28, -15: 28 / 3.1, -20: 73 / 29; -10 is the one pole
  # set where both approximators track on every seed. Chosen by that scan, not by a
  # rule: the adaptive loop's sensitivity to the observer bandwidth is not explained here.
  observer_poles: [[-10.0], [-10.0, -12.0]]
