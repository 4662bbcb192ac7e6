# The proposed H-infinity indirect adaptive controller (40)-(47) with Sec. 5.1's gains,
# which are the schema's defaults (it2exp.config.ControllerConf).
kind: iait2f
