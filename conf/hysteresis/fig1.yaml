# The backlash-like hysteresis of Fig. 1: alpha = 1, c = 3.1635, B1 = 0.345.
enabled: true
alpha: 1.0
c: 3.1635
b1: 0.345
