# No fuzzy system: what the comparators (controller=pd, computed_torque, slotine_li) select.
kind: none
