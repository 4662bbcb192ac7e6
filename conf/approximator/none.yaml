# No fuzzy system: what the comparators (controller=pd, computed_torque, slotine_li,
# sliding_mode) select.
kind: none
