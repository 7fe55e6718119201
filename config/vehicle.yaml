# Parallel (pre-transmission) hybrid electric vehicle of the paper (Zhao, Lv, Hofman 2019).
# Table 1 gives the ratings, mass and road-load data. What Table 1 omits comes from measured public
# data in config/data/ (sources, versions, columns and scaling: config/data/README.md; the ADVISOR
# data carry their licence notice in config/data/LICENSE-ADVISOR.txt). Values marked "assumed"
# are our own choices. Data file names are relative to the directory of this file.
# Units: SI unless a key carries a unit suffix (_kw, _kmh, _rpm, _ah, _mj_per_kg, _kg_per_l).
# Loader: hev_ecms_ros/core/powertrain/params.py (rejects unknown keys and out-of-range values).

body:
  rolling_coefficient: 0.013   # C_r, Table 1 ("road resistance")
  drag_coefficient: 0.32       # C_d, Table 1
  frontal_area: 2.2            # A_f m², Table 1 ("drag area")
  wheel_radius: 0.3            # m, Table 1 ("radius of tire")
  air_density: 1.20            # kg/m³, assumed: dry air at 20 °C and 1013 hPa (1.204)
  gravity: 9.81                # m/s², standard gravity (9.80665) rounded

# Mass build-up, paper eq. 12: m_all = m_int + k1·P_ice + k2·P_em + k3·Q, with the ratings taken
# from the engine / motor / battery sections below. k1..k3 are assumed specific masses of a
# gasoline engine with ancillaries (1.0 kg/kW), a PM motor with inverter (1.0 kg/kW) and a
# ~230 V NiMH/Li-ion pack incl. housing (7.5 kg/Ah, i.e. ~45 kg for 6 Ah ≈ 1.5 kWh).
# m_int is then chosen so that Table 1's ratings (130 kW, 35 kW, 6 Ah) give exactly Table 1's
# total mass: 1380 + 1.0·130 + 1.0·35 + 7.5·6 = 1590 kg.
mass:
  equivalent_inertia_mass: 1380.0   # m_int kg (glider + rotating-inertia equivalent), see above
  k1_kg_per_kw: 1.0                 # assumed
  k2_kg_per_kw: 1.0                 # assumed
  k3_kg_per_ah: 7.5                 # assumed

transmission:
  # Hyundai A6MF2 6-speed automatic as in the 2011 Sonata (SAE International, Automotive
  # Engineering, "Hyundai launches its first proprietary 6-speed automatic", 14 Dec 2009): the
  # 2011 Sonata Hybrid, a pre-transmission parallel HEV sedan like the paper's, pairs its motor
  # with a six-speed automatic; the hybrid variant's own ratios were not found. Overall ratio =
  # gear ratio x final drive: 12.152 7.608 5.193 3.999 2.885 2.227; 6th turns the engine at
  # 2363 rpm at 120 km/h.
  gear_ratios: [4.212, 2.637, 1.800, 1.386, 1.000, 0.772]
  final_drive_ratio: 2.885
  efficiency: 0.95                  # gearbox + final drive, assumed (docs/design_decisions.md)
  # Speed-only schedule, gear g+1 from upshift_speed_kmh[g] on: ADVISOR's parallel-HEV control
  # file PTC_PAR.m upshifts at light load (load 0) where the current gear turns the engine at
  # w_min + 0.20 (w_max - w_min) of the fuel map's speed range, here 111.0 + 0.20 (708.2 - 111.0)
  # = 230.4 rad/s (2201 rpm); v = 230.4 rad/s x 0.3 m / overall ratio. (PTC_PAR.m adds the
  # unscaled w_min to the scaled range; we scale both ends of the engine actually fitted.)
  upshift_speed_kmh: [20.48, 32.71, 47.93, 62.24, 86.27]
  # Kick-down (assumed, as a driver or shift logic would): where the scheduled gear cannot
  # deliver the traction torque (steep climbs at speed), use the highest lower gear that can
  # (what it counts on: below) without exceeding the engine's highest speed.
  power_downshift: true
  # What the kick-down counts on. false: the highest gear (<= the scheduled one, within the
  # engine's speeds) in which the engine alone delivers the traction torque at full load, where
  # one exists; engine + motor only where none does. It is the optimum's own choice: given both
  # rules' gears as candidates wherever they differ, DP takes the engine-alone gear at 95-100 %
  # of those samples on pass/descent (every ECMS likewise, every one on the flat scenarios),
  # and DP with the choice is within 0.00-0.12 % of this rule's fuel; against the engine + motor
  # rule DP burns 5.3-6.2 % less on pass/descent (1.35 / 0.87 % less on flat scenario 1 / 2), and
  # no sample leaves the engine alone short in its gear (docs/results.md, the paragraphs after
  # "The reserve"). true: the kick-down counts on engine + motor, the motor's share at the
  # battery's soc_min discharge limits, so the higher gear is kept where the motor must assist
  # (a pack at the window's bottom cannot give it: the demand then goes short).
  kick_down_counts_motor: false

engine:
  # Measured map of the US EPA NVFEL ALPHA package "2014 Mazda 2.0L SKYACTIV Engine LEV III
  # Fuel" (version 2018-02, package 2018-03-29; a US Government work): fuel rate over speed and
  # torque ("Fuel Map Data" sheet) and the full-load (WOT) curve, as published.
  fuel_map: data/engine_fuel_map.csv
  full_load: data/engine_full_load.csv
  # LHV of the map's test fuel: the sheet's efficiency column equals P / (fuel rate x LHV) with
  # LHV = 41.835 MJ/kg on every row (the package's LEV III certification fuel).
  map_lower_heating_value_mj_per_kg: 41.835
  # Scaled to Table 1 as ADVISOR/ALPHA scale a component: torque x 0.91449 (200.1 -> 183 N m),
  # then speed x 1.22961 (the curve's peak 115.6 kW x 0.91449 -> 130 kW), fuel rate x both
  # (BSFC unchanged at corresponding points); the loader derives both factors from the two
  # ratings below and the curve. The engine then runs from 111.0 rad/s (1060 rpm) to
  # 708.2 rad/s (6763 rpm), the scaled lowest and highest map speeds; its full load at 6763 rpm gives 122.3 kW (the map has
  # no fuel data at the scaled curve's 130 kW point, 7378 rpm).
  max_power_kw: 130.0               # Table 1
  max_torque: 183.0                 # N m, Table 1 (peak of the scaled full-load curve)
  # fit: eq. 18 quadratic per map speed (relative least squares, c3 >= 0); map: the map itself.
  fuel_model: fit
  lower_heating_value_mj_per_kg: 42.5   # gasoline, assumed (docs/design_decisions.md)
  fuel_density_kg_per_l: 0.75           # gasoline, within EN 228's 0.720-0.775 kg/l at 15 C

motor:
  # ADVISOR 2003 data file MC_PM49.m: Honda 49 kW (continuous) PM motor + controller, data from
  # Honda R&D Americas (mc_validation=1): efficiency over speed and torque, both quadrants, and
  # the source's torque envelope. Scaled as the engine (ADVISOR's rule; the loader derives the
  # factors): torque x 0.47376 (274.4 -> 130 N m), speed x 1.50839 (the envelope's peak
  # 48.98 kW x 0.47376 -> 35 kW), losses x both.
  efficiency_map: data/motor_efficiency_map.csv
  max_torque_curve: data/motor_max_torque.csv
  max_power_kw: 35.0                # Table 1
  max_torque: 130.0                 # N m, Table 1; limit = min(130, 35 kW / w), both directions
  # fit: eq. 15 quadratic per quadrant and map speed through the zero-torque loss; map: the map.
  loss_model: fit

battery:
  # ADVISOR 2003 data file ESS_LI7_temp.m: 6 Ah Saft Li-ion cell tested by NREL
  # (ess_validation=2), 25 C row: open-circuit voltage, discharge and charge resistance over SoC.
  cell_data: data/battery_cell.csv
  # Sizing choice, not data: 66 cells in series give Voc 229-253 V over the 30-90 % window (the
  # 230-257 V pack of docs/design_decisions.md).
  cells_in_series: 66
  capacity_ah: 6.0                  # Q, Table 1 (the cell file: 7.0 Ah at C/3, 25 C)
  cell_min_voltage: 2.0             # V, ess_min_volts of ESS_LI7_temp.m (per cell)
  cell_max_voltage: 3.9             # V, ess_max_volts of ESS_LI7_temp.m (per cell)
  max_discharge_current: 100.0      # A, ETH DPM example (the cell file gives no current limit)
  max_charge_current: 125.0         # A (magnitude), ETH DPM example; the window caps it
  soc_min: 0.3                      # assumed operating window
  soc_max: 0.9                      # assumed operating window

converter_efficiency: 0.95          # eta_mb of eq. 20, ETH DPM example (Guzzella & Sciarretta)
aux_power: 300.0                    # W on the battery bus, assumed (lights, ECUs, pumps)
