# A constant delay tau on the drift of the same channel as (67) (delay.channels).
kind: constant
tau: 0.04
