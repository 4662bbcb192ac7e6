# Slotine & Li's adaptive manipulator controller with the regressor of (64) (+ gravity on
# the vertical arm); gains in controller.slotine_li (it2exp/config.py: SlotineLiConf;
# it2exp/control/laws.py: slotine_li_law).
defaults:
  - override /approximator@_global_.approximator: none
kind: slotine_li
