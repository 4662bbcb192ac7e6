# Our reading of "the type-1 controller of [24]" (errata 9): the same observer-based
# indirect adaptive design and gains without the delay and hysteresis terms (u_a, u_s,
# theta0_hat). Combine with approximator=type1 for the paper's comparison, or with it2 to
# separate effects.
defaults:
  - iait2f

kind: baseline
