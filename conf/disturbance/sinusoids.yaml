# d_i(t): a sum of disturbance.n_components sinusoids with random phases drawn per seed.
kind: sinusoids
amplitude: 0.1
