# hev-ecms import (hev_ecms_ros/gnsslog/drive.py): how a GNSS log's gaps are read.
# A gap is a step longer than gap_factor x the log's median step (at least one fix missing).
# Unknown or missing keys and out-of-range values are rejected with a message naming the key.
gap_factor: 1.5
# A gap whose two fixes are no farther apart than the horizontal accuracy of a fix
# (config/gnss.yaml horizontal_accuracy_m) could have been spent standing: loggers that write
# only while moving leave such gaps at every stop. It is read as a stop (the receiver's rate
# filled in at the standing position, speed 0) when it lasts at most stop_max_gap_s: the longest
# cycle of a fixed-time traffic signal, 180 s (FHWA Traffic Signal Timing Manual, FHWA-HOP-08-024,
# 2008, section 5.2.3: cycle lengths above 180 s are not recommended); a longer standstill is a
# parked car, not part of the drive. Every other gap is a dropout: left as it is (nothing
# invented); the history node bridges at most config/gnss.yaml max_gap_s of it.
stop_max_gap_s: 180.0
