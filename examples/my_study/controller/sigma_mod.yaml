# IAIT2F with the sigma-modification of sigma_modification.py (its module on PYTHONPATH).
defaults:
  - iait2f
kind: sigma_mod
_target_: sigma_modification.SigmaModification
params: {sigma: 0.1}
