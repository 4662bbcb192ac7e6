# Type-1 fuzzy approximator: the same 7 Gaussian sets with certain means (delta unused,
# 0 so that the config says so).
kind: type1
delta: 0.0
