# The integrator settings of Sec. 5: all the schema's defaults (it2exp.config.SimConf).
