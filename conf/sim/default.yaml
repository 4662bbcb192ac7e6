# Fixed step 0.01 s (Sec. 5); the horizon is not stated (errata 8), 20 s shows the figures.
# method=rk4 evaluates the control law at every stage (a continuous-time controller);
# zoh holds it over each step (which destabilizes the high-gain loop).
dt: 0.01
horizon: 20.0
method: rk4
divergence_bound: 1.0e6
record_every: 1
