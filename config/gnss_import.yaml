# hev-ecms import (hev_ecms_ros/gnsslog/drive.py): how a GNSS log's gaps are read.
# A gap is a step longer than gap_factor x the log's step (its most frequent one): at least one
# fix missing. Unknown or missing keys and out-of-range values are rejected naming the key.
gap_factor: 1.5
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
