# hev-ecms import (hev_ecms_ros/gnsslog/drive.py): how a GNSS log's gaps are read.
# A gap is a step longer than gap_factor x the log's step: at least one fix missing. The log's
# step is its most frequent one, except in a log whose steps are all whole seconds: there it is
# the shortest (a variable-rate recorder stamps its points at its clock's 1 s; a 2 s logger's
# steps are all 2 s, so its step stays 2 s). Unknown or missing keys and out-of-range values are
# rejected naming the key.
gap_factor: 1.5
# Variable-rate logs. Garmin's "smart recording" (the default of its Edge and Forerunner
# devices) "records key points where you change direction, speed, or heart rate" (Garmin Edge
# 820 owner's manual, Data Recording): the points it leaves out are where the motion did not
# change, 1-10 s apart (a Garmin Edge 500 ride, fitdecode's test file sample-activity.fit: 1-10
# s while moving; an Edge 200: 1-22 s). Read by the gap rule alone, 65 % of that ride's time
# was dropouts. So a gap that is no stop is read by what its fixes say: when the distance
# between them is within the accuracy of both (2 x config/gnss.yaml horizontal_accuracy_m) of
# the mean of the speeds at its ends held over it (the log's speeds; without them the mean
# speeds of the steps before and after), and the speed change is within the tyre adhesion
# limit, the vehicle went straight at speeds linear between the ends as far as the fixes can
# tell, and the samples between are interpolated at the log's step, every field linear in time
# (as the history node bridges up to config/gnss.yaml max_gap_s). Otherwise it is a dropout:
# a standstill of t s inside it at the ends' speed v leaves the distance short by v t (over 18 m
# for t > 1.2 s at 15 m/s), a bend leaves the chord shorter than the path, a change of speed
# not linear in time leaves the distance off the held mean. No maximum step: the allowance
# bounds the mean speed's error over a step of T s by 18 m / T, tighter the longer the step.
# Measured on the Edge 500 ride: |distance - held mean| median 0.7-1.0 m, 90th percentile 2.8 m,
# over its 1-10 s moving steps.
# A gap whose two fixes are no farther apart than the horizontal accuracy of a fix
# (config/gnss.yaml horizontal_accuracy_m), and whose end speeds (when the log has speeds) held
# over the gap would not cover more than that either, and in which the car can brake from its
# start speed to 0 and regain its end speed at the tyre adhesion limit (config/gnss.yaml
# road_adhesion_peak: (v0 + v1) / (mu g) <= the gap), could have been spent standing: loggers
# that write only while moving leave such gaps at every stop. It is read as a stop (the log's
# rate filled in at the standing position, speed 0) when it lasts at most stop_max_gap_s.
# Assumed: 180 s, the long end of the cycle lengths of fixed-time traffic signals (FHWA Traffic
# Signal Timing Manual, FHWA-HOP-08-024, 2008, chapter 5, cycle length); a longer standstill is
# taken as a parked car, not part of the drive. Every other gap is a dropout, left as it is
# (nothing invented); the history node bridges at most config/gnss.yaml max_gap_s of it.
stop_max_gap_s: 180.0
# s: a gap between fixes at least this long ends a drive: the break a driver must take after
# 4.5 h of driving (Regulation (EC) No 561/2006, Article 7: 45 min). A log holding several
# drives (a logger left on for days) is refused naming the first such gap: one import is one
# drive, and the cycle file's reader would interpolate across the gap second by second.
drive_max_gap_s: 2700.0
# s: a step faster than the vehicle's top speed beyond the horizontal accuracy of both its fixes
# (config/gnss.yaml horizontal_accuracy_m) is a position jump. The accuracy is a distance that
# two fixes may be apart at most once, not once per step: judged over one step of a 10 Hz log
# it would allow 2 x 9 m in 0.1 s, 180 m/s above the top speed. So the positions are also
# judged from each fix to the first fix at least jump_span_s later: over 1 s, the step of a
# 1 Hz receiver (NMEA 0183's usual rate, the rate the step rule alone was checked at), the
# allowance adds at most 18 m/s at any rate. A longer span would let a vehicle at top speed
# hide a larger position error.
jump_span_s: 1.0
# s: a speed from positions (a log without speeds: GPX 1.1 tracks, GGA/GLL-only NMEA, CSVs of
# lat/lon) is the geodesic path from the last fix at least speed_span_s / 2 = T before to the
# first fix at least T after, through the fix itself, over the time between (shorter near a
# dropout or jump; hev_ecms_ros/gnsslog/drive.py span_speeds). 2 s is the span a 1 Hz log's two
# neighbours already give (NMEA 0183's usual rate), so a 1 Hz log's speeds are as they were; at
# 10 Hz two neighbours would span 0.2 s. A fix's position error, sigma per axis, gives a speed
# error of sigma sqrt(2) / speed_span_s RMS whatever the rate (the error of the middle fix
# cancels along the track): 0.71-2.1 m/s for sigma 1-3 m, and at most 2 x 9 m / 2 s = 9 m/s for
# fixes within config/gnss.yaml horizontal_accuracy_m; the error across the track adds
# sigma^2 / (v T^2), 0.9 m/s at 10 m/s and sigma 3 m. Over +-T the difference is exact for
# constant acceleration; an acceleration varying within |a| <= a_max (tyre adhesion, 0.9 g) over
# the span biases it by at most a_max T / 2 = 4.4 m/s (braking to a standstill and pulling away
# at the limit; a span cut one-sided at a segment's end: the same bound). A longer span halves
# the noise and doubles that bias. On a bend the legs to the span's ends are chords of the arc
# driven: short by 1 - sin(x) / x, x = a_lat T / (2 v); at the adhesion limit 3 % at 36 km/h,
# 1 % at 72 km/h (GPSBabel's kalman_q_scale_sim_input.csv, a right-angle corner taken at
# 36 km/h in no time, which no car can, reads 30.7 km/h there).
speed_span_s: 2.0
