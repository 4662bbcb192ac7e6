# The interval type-2 fuzzy approximator (16)-(28) of Sec. 5.1: the schema's defaults
# (it2exp.config.ApproximatorConf; the centres are not given in the paper, errata 8).
kind: it2
