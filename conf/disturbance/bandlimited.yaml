# d_i(t): band-limited Gaussian noise (disturbance.bandwidth in rad/s), drawn per seed.
kind: bandlimited
amplitude: 0.1
