# One channel, y_m = 0.5 sin t.
amplitude: [0.5]
omega: [1.0]
phase: [0.0]
offset: [0.0]
