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
# A fix alone at either end of the log (first or last in the file's record order too) more
# than this from its neighbour in time, yet no farther from it than the vehicle's top speed
# (config/vehicle.yaml) covers in one step of the log plus the horizontal accuracy of both
# fixes (config/gnss.yaml horizontal_accuracy_m; the allowance of a position jump) is a
# receiver clock glitch (seen in FIT files: the first fix hours back, the last hours ahead),
# not a drive: skipped and counted. A single fix only: a drive needs 2 fixes, and 2 or more
# can be a short drive (drive.py clock_glitches).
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
# Where a half-span holds more than one step (5-10 Hz) that is not enough: the next sample's
# span has two new end fixes, so consecutive speeds differ by their noise, an acceleration
# noise of sigma / (T dt) sd (10 sigma m/s^2 at 10 Hz, 20 m/s^2 at sigma 2 m: twice the tyre
# adhesion limit; p99 25.5 and 51.9 m/s^2 at sigma 1 and 2 m, table below). There each position
# the path is taken through is first smoothed over its own span (drive.py smoothed_positions:
# a local line in time with tricube weights, the paper's eq. 9 rule of core/smoothing.py, over
# the same span: no other window), within its segment; a 1 Hz or 2 s log's spans are its
# neighbours and its positions are used as logged, to the bit. Inside a segment the line's value
# is the tricube-weighted mean l of the fixes within T (sum l^2 = 0.071 at 10 Hz, 0.142 at 5 Hz;
# the slope of a line fitted over one span instead would carry 0.59 sigma m/s of noise and 2.0
# sigma m/s^2, three and six times as much). Derived, for white noise of sigma per axis
# (test/gnsslog/test_speed_span.py holds the import to them):
# - speed RMS along the track sigma sqrt(2 sum l^2) / 2T: 0.19 sigma (10 Hz), 0.27 sigma (5 Hz);
# - acceleration sd sigma sqrt(2 sum dl^2) / (2T dt) (dl the change of l by one step): 0.33 and
#   0.46 sigma m/s^2: at sigma 1-3 m 0.33-1.0 and 0.46-1.4 m/s^2, p99 (2.58 sd) at most 2.6 and
#   3.6 m/s^2, under half the adhesion limit; for fixes scattered as horizontal_accuracy_m says
#   (9 m at 95 %: sigma 3.7 m) p99 3.2 and 4.4 m/s^2. Every fix off by up to 9 m at worst:
#   speed 9 m/s as before, acceleration 2 x 9 m x 2 max(l) / (2T dt) = 15.6 m/s^2 (was 180);
# - a standing car: two legs between smoothed positions T apart (their weights overlap by half),
#   per axis sd s = sigma sqrt(2 sum l^2 - 2 sum l_m l_(m+K)), mean speed s sqrt(pi / 2) / T:
#   0.42 sigma (10 Hz), 0.59 sigma (5 Hz) (as logged sigma sqrt(pi) = 1.77 sigma);
# - bias: the speed is a positive-weighted mean of the true speeds over +-2T (the span's box
#   convolved with l): exact for constant acceleration; within |a| <= a_max at most a_max E|U +
#   S| = 0.57 a_max T = 5.1 m/s (the V of braking to a standstill at the limit and pulling away
#   at once; 0.5 a_max T as logged); a hard stop at the limit reads 0.29 a_max T = 2.5 m/s at
#   the moment it stops and 0 from 2T after; the start of such braking reads 2.5 m/s low;
#   a bend: the smoothed arc lies inside the arc driven, at the adhesion limit 8.5 % short at
#   36 km/h, 2.2 % at 72 km/h (the chords alone: 3 %, 1 %). Measured on noise-free 10 and 5 Hz
#   tracks: 5.05 m/s, 2.2-2.4 m/s, -2.53 m/s, 8.5 %, 2.2 %.
# Time-correlated noise (first-order Gauss-Markov) of correlation time tau >> T moves a span's
# ends together: the speed error has sd about sigma / sqrt(T tau) (0.13 sigma at tau = 60 s,
# assumed from D. L. Wilson, "Correlation of errors": the autocorrelation of a Garmin 12XL's
# horizontal errors bends at about 1 minute), with or without the smoothing.
# Measured (python -m benchmarks noisy --before <checkout of the rule as logged>: the
# Regensburg drive's longest part, 1110 s with five stops, driven along its fixes at its logged
# speeds at 10 and 5 Hz, fixes displaced by noise of sigma per axis, GPX without speeds;
# hev-ecms simulate --cycle X.csv --strategy aecms; docs/real_drives.md has the table):
# fuel L/100 km, true speeds 5.084; white sigma 1 m: 7.519 as logged -> 4.996 smoothed (10 Hz),
# 7.760 -> 5.219 (5 Hz); sigma 2 m: 12.884 -> 5.651, 13.744 -> 6.310; Gauss-Markov 60 s, sigma
# 2 m: 5.059 -> 4.932, 5.024 -> 4.884. Standing mean at sigma 2 m 12.9 -> 2.8 km/h (10 Hz).
speed_span_s: 2.0
