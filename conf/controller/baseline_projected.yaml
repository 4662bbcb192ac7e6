# The second reading of [24] (errata 9b): the baseline's indirect adaptive law with Ĝ
# projected onto {(Ĝ + Ĝ^T)/2 >= g_min I} before the plain inverse of (40), as the indirect
# adaptive fuzzy literature keeps Ĝ invertible. g_min = 0.1 lies below the arm's
# lambda_min(M(q)^-1) = 0.168 for every q2, so the set holds the true G = M^-1 (65).
defaults:
  - baseline
g_min: 0.1
regularization: none
