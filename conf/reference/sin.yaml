# y_m = [sin t, sin t] (Sec. 5.1): the schema's defaults (it2exp.config.ReferenceConf).
