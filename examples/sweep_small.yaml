# A small sweep that runs in under a minute on a 2-core machine:
#   hev-ecms sweep --spec examples/sweep_small.yaml --out out/sweep_small
# Two cycles (the standard JN1015 and a CSV file, resampled from 2 s to 1 s) x the predictive
# ECMS (Markov prediction every H s, 2 seeds) and the A-ECMS (deterministic: run once) x the
# configured vehicle and one with an 8 Ah battery (eq. 12 adds its mass). The references ecms-opt
# (beta_opt) and dp run once per cycle and vehicle. Paths are relative to this file.
cycles: [jn1015, cycles/ece15_2s.csv]
roads: [flat]
strategies: [predictive, aecms]
horizons: [450]
seeds: 2
vehicle: [{}, {battery.capacity_ah: 8}]
