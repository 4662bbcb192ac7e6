# Sec. 5.2, (67): f_2 evaluated at x(t - tau(t)), tau(t) = amplitude sin(omega t) with the
# schema's amplitude, omega and channels (it2exp.config.DelayConf). tau(t) < 0 half the
# time (errata 6): delay.negative=abs uses |tau|, delay.negative=clip uses max(tau, 0).
kind: sinusoidal
