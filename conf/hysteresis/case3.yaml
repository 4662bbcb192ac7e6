# Sec. 5.3: the backlash-like hysteresis (4)-(6), whose alpha, c and B1 are the schema's
# defaults (it2exp.config.HysteresisConf, where errata 7 on c = B1 is noted).
enabled: true
