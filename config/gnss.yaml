# Plausibility bounds and repair policy of the GNSS inputs of the history node
# (hev_ecms_ros/core/onboard/quality.py; the policy per case: docs/reliability.md).
# The top speed bound is not set here: it is the vehicle's own, from config/vehicle.yaml
# (engine.max_speed_rpm / the smallest overall ratio x body.wheel_radius).
# Unknown or missing keys and out-of-range values are rejected with a message naming the key.

# |acceleration| <= road_adhesion_peak * g: the tyres cannot transmit more. Peak coefficient of
# road adhesion of dry asphalt and concrete 0.8-0.9 (J. Y. Wong, Theory of Ground Vehicles,
# 4th ed., Wiley 2008, Table 1.3); the upper end is taken so that only the impossible is flagged.
road_adhesion_peak: 0.9
# |grade| <= this between two fixes, the clip of every slope derived from altitude
# (hev_ecms_ros/core/cycles/grade.py), and the steepest step of a route profile or preview, a
# cycle's own road included (hev_ecms_ros/core/cycles/routes.py): the steepest public road on
# record, Ffordd Pen Llech, Harlech, Wales, 37.45 % (Guinness World Records, 2019).
max_grade_pct: 37.45
# m: distance window of the road grade derived from GNSS altitude (core/cycles/grade.py: a
# causal least-squares line of altitude over travelled distance, the last grade_window_m
# metres; delay half the window). NREL's GradeIT (Road Grade Inference Tool, github.com/NREL/
# gradeit, gradeit/elevation/filtering.py) filters elevation with a cubic Savitzky-Golay
# filter whose default window is set to remove elevation spikes up to filter_width = 2500 ft
# (762 m) wide; that width is taken here as the window, so a spike or settling excursion
# narrower than it is averaged over it. GradeIT's own window (5 x that width, centred,
# non-causal) cannot be used onboard: a causal window of that span would lag the road by
# ~1.9 km, about the shortest hill of config/scenario.yaml closed_road (2000 m).
grade_window_m: 762.0
# Position accuracy of a GNSS fix, 95 %, global average: <= 9 m horizontal, <= 15 m vertical
# (GPS Standard Positioning Service Performance Standard, 4th ed., 2008, Table 3.8-1). An
# altitude step larger than the grade allows plus altitude_accuracy_m is implausible; the
# direction of the velocity is checked against the displacement between fixes only when both
# exceed horizontal_accuracy_m.
altitude_accuracy_m: 15.0
horizontal_accuracy_m: 9.0
# Longest gap the history node bridges: a dropout of at most this many seconds is interpolated
# linearly, an unusable value is held for at most this long after the last good one. Assumed
# (no standard found): a GNSS outage under a bridge or in an underpass lasts a few seconds;
# across longer gaps a linear interpolant would invent the driving (stops, accelerations), so
# they are reported as dropouts instead.
max_gap_s: 5.0
