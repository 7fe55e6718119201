# Parallel (pre-transmission) hybrid electric vehicle of the paper (Zhao, Lv, Hofman 2019).
# Table 1 gives the ratings, mass and road-load data; everything Table 1 omits follows the ETH
# DPM example HEV (Guzzella & Sciarretta, "Vehicle Propulsion Systems", 3rd ed., Springer 2013,
# and the ETH QSS/DPM toolbox example that book uses), which the paper's vehicle resembles
# (6 Ah battery, 130 N·m motor, 0.3 m wheel). Values marked "assumed" are our own choices.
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
  # Overall ratios incl. final drive, ETH DPM example HEV (Guzzella & Sciarretta).
  ratios: [17.0, 9.6, 6.3, 4.6, 3.7, 3.5]
  efficiency: 0.95                  # gearbox + final drive, ETH DPM example HEV
  # Speed-based schedule (assumed): gear g+1 from upshift_speed_kmh[g] on. Checked on load:
  # the engine speed stays <= engine.max_speed_rpm at the top of each gear's band and
  # >= engine.idle_speed at the bottom of the band of every gear above the first.
  upshift_speed_kmh: [20.0, 35.0, 50.0, 70.0, 90.0]
  # Kick-down (assumed, as a driver or shift logic would): where the scheduled gear's engine +
  # motor cannot deliver the traction torque (steep climbs of the random road at speed), use
  # the highest lower gear that can without exceeding max_speed_rpm. Without it the scenario
  # roads contain samples beyond the powertrain's capability in the scheduled gear.
  power_downshift: true

engine:
  max_power_kw: 130.0               # Table 1
  max_torque: 183.0                 # N·m, Table 1 (peak of the full-load curve)
  idle_speed: 100.0                 # rad/s, ETH DPM example HEV
  # 130 kW at a 183 N·m peak needs >= 130e3/183 = 710 rad/s = 6784 rpm, so the 6000 rpm of a
  # typical engine cannot reach Table 1's power: assumed 7000 rpm (a high-revving 2.0 l engine).
  max_speed_rpm: 7000.0
  # Full-load torque curve (assumed shape; plateau at Table 1's 183 N·m). The usable limit is
  # min(curve, max_power / speed), so the rated 130 kW is reached at 710 rad/s.
  full_load_speed: [100.0, 150.0, 200.0, 300.0, 400.0, 550.0, 733.04]        # rad/s
  full_load_torque: [120.0, 140.0, 160.0, 178.0, 183.0, 183.0, 183.0]        # N·m
  # Willans description (Guzzella & Sciarretta ch. 3): P_engine = e(w,T)·P_fuel − T_fric(w)·w,
  # indicated efficiency e0(w) and friction/drag torque T_fric(w) over speed as in the ETH DPM
  # example (e ≈ 0.42–0.45, T_fric ≈ 22–30 N·m). Assumed: near full load the efficiency drops,
  # e(w,T) = e0(w)·(1 − full_load_efficiency_drop·(T/T_max(w))²) (enrichment), which gives the
  # small convex term c3 > 0 of eq. 18. Eq. 18's c1, c2, c3 are relative least-squares
  # fits of this description at each fit speed (fit_samples torques evenly from 0 to T_max(w));
  # the fit's largest relative error is below 1 %.
  willans_speed: [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 733.04]          # rad/s
  indicated_efficiency: [0.42, 0.44, 0.45, 0.45, 0.445, 0.435, 0.42]         # -
  friction_torque: [22.0, 23.0, 24.5, 26.0, 27.5, 28.5, 30.0]               # N·m
  full_load_efficiency_drop: 0.08   # assumed: 8 % lower indicated efficiency at full load
  fit_speed_count: 32               # fit speeds evenly spaced from idle to max speed
  fit_samples: 41
  lower_heating_value_mj_per_kg: 42.5   # gasoline, ETH DPM example / Guzzella & Sciarretta
  fuel_density_kg_per_l: 0.75           # gasoline, ETH DPM example

motor:
  max_power_kw: 35.0                # Table 1
  max_torque: 130.0                 # N·m, Table 1; limit = min(130, 35 kW / w), both directions
  # Smooth loss model (assumed, shaped to peak near 0.9 like the ETH DPM example motor map):
  # P_loss(w,T) = loss_constant + loss_speed·w + loss_speed_squared·w² + loss_torque_squared·T²,
  # P_electric = T·w + P_loss, i.e. eq. 15 with u4 = loss_torque_squared, u5 = w and
  # u6 = loss_constant + loss_speed·w + loss_speed_squared·w². The loss applies whenever the
  # shaft turns (the motor sits on the gearbox input shaft and always spins with it).
  # Resulting map: peak efficiency 0.90 (at ~510 rad/s, 68 N·m), 0.83 at the corner point
  # (270 rad/s, 130 N·m); no-load loss 1.16 kW at 300 rad/s.
  loss_constant: 200.0              # W (inverter/control)
  loss_speed: 2.0                   # W/(rad/s) (bearing friction, hysteresis)
  loss_speed_squared: 0.004         # W/(rad/s)² (eddy currents, windage)
  loss_torque_squared: 0.35         # W/(N·m)² (copper losses)

battery:
  capacity_ah: 6.0                  # Q, Table 1
  # Open-circuit voltage and internal resistance over SoC (assumed tables spanning the ETH DPM
  # example's ranges: Voc 230–257 V, R 0.3–1.75 Ω). Discharge resistance rises at low SoC,
  # charge resistance at high SoC; linear interpolation between breakpoints.
  soc_breakpoints: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
  open_circuit_voltage: [230.0, 238.0, 244.0, 249.0, 253.0, 257.0]    # V
  resistance_discharge: [1.75, 0.90, 0.50, 0.36, 0.30, 0.30]          # Ω
  resistance_charge: [0.30, 0.32, 0.40, 0.55, 0.90, 1.75]             # Ω
  max_discharge_current: 100.0      # A, ETH DPM example
  max_charge_current: 125.0         # A (magnitude), ETH DPM example
  soc_min: 0.3                      # assumed operating window
  soc_max: 0.9                      # assumed operating window

converter_efficiency: 0.95          # eta_mb of eq. 20, ETH DPM example
aux_power: 300.0                    # W on the battery bus, assumed (lights, ECUs, pumps)
