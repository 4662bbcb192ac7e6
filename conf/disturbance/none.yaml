# d = 0 (the paper does not state its d; errata 8).
kind: none
