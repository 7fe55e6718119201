# Energy-management parameters (ECMS, predictive update, SoC feedback, A-ECMS, DP).
# Loaded by hev_ecms_ros.core.ems.load_ecms_params; unknown keys and out-of-range values are
# rejected with a message naming the key. SoC is a fraction (0..1) inside the core.

ecms:
  # What the Hamiltonian H = P_f + beta * P_batt prices: "electrochemical" = V_oc * I, the
  # battery's chemical power (aux load and I^2 R included), which Pontryagin's principle gives
  # (the costate multiplies dSoC/dt = -I / (3600 Q)); "terminal" = P_b, the battery terminal
  # power of eq. 24 as the paper prints it. Measured in docs/design_decisions.md.
  cost: electrochemical
  # Motor-torque grid between the motor limits at the current shaft speed (paper eq. 21-24 are
  # minimised over this grid plus the exact pure-electric and engine-only points). 61 keeps the
  # torque step near 4 N·m for a 130 N·m / -130 N·m motor (41-81 was the range considered).
  n_candidates: 61
  # Equivalence factor used before any solve has succeeded (predictive / A-ECMS start value).
  # Assumed: 1 / (eta_engine * eta_electric) ~ 1 / (0.35 * 0.9) ~ 2.8 is the usual order.
  beta_initial: 2.8
  # Initial bracket for the charge-sustaining beta root search; each side that does not bracket
  # the root is widened by the bracket width, up to `bracket_expansions` times, never beyond
  # beta_limits. Around beta_initial: measured on scenarios 1-2 (road and flat) this solves in
  # ~1 s where [2.0, 3.5] took ~2 s (runs at extreme beta pin the SoC at a limit and are slow).
  beta_bracket: [2.5, 3.0]
  # Range every online beta (eq. 25 update, A-ECMS) is clipped to. Assumed: beta <= 0 would make
  # battery energy free or rewarded, and beyond ~6 (1 / (0.3 * 0.55)) no engine/electric path
  # is that poor; the clip is recorded in the update log.
  beta_limits: [1.0, 6.0]
  bracket_expansions: 6
  # Terminal-SoC tolerance of the beta_opt solve: 0.01 percentage points (the references'
  # resolution, docs/design_decisions.md).
  soc_tolerance: 1.0e-4
  # brentq stopping tolerance on beta (absolute).
  beta_xtol: 1.0e-5
  beta_max_iter: 60
  # Implementation of the hot paths (candidate evaluation and choice, fixed-beta runs, beta
  # solves, DP stages, the node's per-sample step): "numba" = compiled kernels
  # (hev_ecms_ros/core/ems/kernels.py), "numpy" = the vectorised reference they are tested
  # against (same choices, fuel and SoC). The environment variable HEV_ECMS_KERNELS=numba|numpy
  # overrides this value.
  kernels: numba

predictive:
  # The update every H s shared by the predictive strategies (predictive, predictive-paper,
  # predictive-ensemble, oracle).
  # predictive-paper only: eq. 25 (paper section 4.2) with beta_k replaced by the new
  # beta_hat, beta_{k+1} = beta_hat_{k+1} + gamma * (x_1 - x_k), x in SoC fraction (that
  # reading: docs/design_decisions.md). The paper does not state gamma; assumed so that
  # 1 pp of SoC deficit raises beta by 0.02 (~1 % of beta); 20 was tried and drove the 6 Ah
  # pack limit to limit.
  gamma: 2.0
  # What to do with a prediction the predictor reports as invalid: "use" it anyway or
  # "keep" the previous beta (the reason is recorded either way).
  invalid_prediction: use
  # History length as a multiple of the horizon (paper section 5.1: 2H, 50 % compression).
  history_factor: 2.0
  # Prior history at t = 0: "database" = the last history_factor*H s of
  # scenario.database_cycle(); "none" = no prediction before H s of driving (keep beta_initial).
  prior: database
  # Seed of the k-th prediction = base_seed + k (k = 0 at t = 0).
  base_seed: 1000
  # End-of-horizon SoC the beta_hat solve aims at on the prediction: "current" = the SoC now
  # (charge sustaining over the horizon, eq. 25's term corrects the drift;
  # docs/design_decisions.md); "initial" = back to x_1 by the end of the horizon (alternative;
  # measured in docs/results.md).
  beta_hat_target: current
  # predictive-ensemble: beta_hat from this many valid predicted candidates per update (the
  # paper's Monte Carlo reading); seeds base_seed + j + i * 100000 for member i of update j.
  ensemble_size: 8
  # Log, at every update of a predictive run, the oracle beta_hat (the same solve on the true
  # next H s from the same SoC) beside the predicted one: a diagnostic of the beta_hat error,
  # one more solve per update (it never changes the run).
  oracle_diagnostic: true

feedback:
  # Continuous SoC feedback of predictive, predictive-ensemble, oracle and aecms (the same
  # law and gains for all): beta(t) = beta_hat_j + kp * (SoC_ref(t) - SoC(t)), clipped to
  # ecms.beta_limits, SoC as a fraction; SoC_ref(t) = x_1 - kinetic_recovery * 0.5 m v(t)^2 /
  # (V_oc(x_1) Q 3600), x_1 the run's initial SoC (no knowledge of the trip's end).
  # kp in beta per unit SoC; kinetic_recovery (eta): share of the vehicle's kinetic energy
  # expected back in the battery when it stops. Both tuned on scenario 1 (flat) only,
  # scenario 2 is the validation: grid kp in {0, 5, 10, 20, 40, 80} x eta in
  # {0, 0.2, 0.25, 0.3, 0.5, 1.0}, predictive at H = 900 and 450 over 3 predictor seeds
  # (`python -m benchmarks.strategy_study tune`), criterion: the smallest worst-case
  # |SoC_T - 70 %| whose SoC-corrected fuel stays within +1 % of beta_opt. With the earlier
  # kick-down (engine + motor) kp = 20, eta = 0.2: worst 0.47 pp, corrected fuel -0.08 ...
  # -0.11 % against beta_opt (eta = 0: 2.8 pp, the final stop from 130 km/h charges the pack;
  # eta = 0.25: 0.78 pp; kp = 10: 1.8 pp; kp = 40: 1.06 pp).
  # Re-checked with the engine-alone kick-down (transmission.kick_down_counts_motor: false,
  # terrain_reserve_s 15), 2026-12-25, same grid, seeds and criterion: it still picks kp = 20,
  # eta = 0.2: worst 0.27 pp, corrected fuel +0.04 ... +0.17 % against beta_opt (eta = 0:
  # 2.57 pp; eta = 0.25: 0.99 pp; kp = 10: 1.44 pp; kp = 40: 0.88 pp; next best kp = 40,
  # eta = 0.3: 0.29 pp at +0.36 ... +0.44 %). Both runs: docs/design_decisions.md, "Feedback
  # gains tuned on scenario 1 only".
  kp: 20.0
  kinetic_recovery: 0.2
  # aecms-terrain: x_ref(t) = clip(x_1 - rho m g (h(t) - h_ref(t)) / (V_oc(x_1) Q 3600),
  # soc_min + reserve, soc_max), h_ref(t) the lowest altitude reached so far. rho, the share of
  # the potential energy that comes back into the battery, is not a tuned number: the
  # powertrain's own model evaluated on a steady descent (engine off, all of the shaft torque
  # through the motor: road load, gearbox, motor loss, converter, charge resistance), chemical
  # energy into the battery over m g v sin(theta). The descent: 50 km/h (the speed limit of most
  # rural mountain roads in the EU) on a 5 % grade (within the 4-8 % that road design
  # guidelines typically allow main roads by class). rho = 0.45 for config/vehicle.yaml.
  terrain_reference_speed_kmh: 50.0
  terrain_reference_grade: 0.05
  # Measured and not kept (docs/results.md, "With the engine-alone kick-down", the rolling
  # item): room only where the pack lacks it. The pack takes the reference descent's
  # regeneration current (~19.4 A) only below x_top ~0.848, where the charge limit of the
  # voltage window (battery.current_limits: (V_max - V_oc) / R_charge) falls to it; x_1 already
  # leaves x_top - x_1 of room, so x_ref = clip(min(x_1, x_top - rho m g (h - h_ref) / E),
  # soc_min + reserve, soc_max) (no free parameter). Criterion, written here before measuring:
  # kept only if aecms-terrain's SoC-corrected gap to DP falls on rolling in both scenarios, no
  # other scenario/road pair's gap grows by more than 0.05 pp, no pair has more shortfall
  # samples, the SoC stays inside the window. Measured (a prototype outside the repo, the
  # cases of `hev-ecms evaluate --scenario 1 2 --road flat closed pass descent rolling
  # --strategy aecms aecms-terrain`, 2026-12-25): rolling +0.870 / +1.149 -> +0.808 / +1.136 %
  # (aecms's to the digit: no hill there rises 111 m above its lowest point), descent -1.00 /
  # -1.38 pp, but closed +0.39 / +0.12 pp and pass +0.40 / +0.32 pp (recovered 76.0 / 80.4 ->
  # 68.7 / 74.6 %): fails; the lowest-point-so-far form stays.
  # Measured and not kept (docs/results.md, the same item): a dead band. A SoC below x_1 by no
  # more than the recoverable potential energy above the lowest point is what the descent
  # back to that point refills (the reference's own assumption), and Pontryagin's principle
  # keeps the costate constant while no constraint binds, so inside [x_ref, x_1] (both less
  # the kinetic term) beta = beta_hat; above x_1 and below x_ref the proportional law (no free
  # parameter; on a flat road it is aecms's law). Thought of on rolling and measured there
  # first; the criterion written here before the validation runs: kept only if, against
  # aecms-terrain, no pair of flat, closed, pass and descent is worse by more than 0.05 pp or
  # has more shortfall samples, the SoC stays inside the window, and rolling improves in both
  # scenarios. Measured (a numpy-path prototype outside the repo, 2026-12-25): rolling +0.870 /
  # +1.149 -> +0.520 / +0.731 % (35.6 / 35.6 % of aecms's gap), closed -0.19 / -0.13 pp, flat
  # equal, no shortfall, but pass +1.84 / +0.44 pp and descent +2.30 / +1.78 pp (where the
  # window binds the pack must be drained, not left to drift): fails. It would also need a
  # lower and an upper reference in the compiled feedback.
  # The reserve the terrain reference keeps above the window's bottom: t seconds of discharge at
  # the pack's current limit (vehicle.yaml battery.max_discharge_current, the most the motor can
  # draw), reserve = I_max t / (3600 Q) = 100 A x 15 s / 21600 A s = 6.94 pp (a floor at
  # 36.9 %). The kick-down takes a gear in which the engine alone delivers wherever one exists
  # (vehicle.yaml transmission.kick_down_counts_motor), so the reserve is for what the pack must
  # still give at the window's bottom: the 300 W auxiliary load, and the motor's assist where no
  # gear lets the engine alone deliver (a shortfall sample: the engine driven beyond its full
  # load). t is tuned on one case, scenario 1 on the pass road (aecms-terrain): the smallest t on
  # a 5 s grid with no shortfall sample there (0 s: 5 samples, 5 s: 6, 10 s: 1, 15 s: 0); the
  # other scenario/road pairs are the validation (docs/results.md, "Where prediction pays").
  terrain_reserve_s: 15.0
  # The reference stop of the stop recovery E_rec(v), the energy a stop from v brings back into
  # the pack by the powertrain's own model (feedback.stop_recovery: road load, gear schedule,
  # gearbox, the motor's torque/power envelope and the battery's charge limits at x_1,
  # converter, charge resistance, auxiliary load; the friction brake takes what the motor
  # cannot), a stop at a constant deceleration from v to 0 on a level road. The deceleration is
  # not tuned: the mean deceleration of the three standard cycles shipped in config/data (WLTC
  # class 3b of UN GTR No. 15, NEDC of UNECE Regulation No. 83, Japan 10-15 mode), every sample
  # with a backward-difference acceleration below 0 pooled: 0.534 m/s^2 (1051 samples; per
  # cycle 0.445 / 0.789 / 0.647). E_rec / (0.5 m v^2) for config/vehicle.yaml: 0.48 at
  # 50 km/h, 0.46 at 70, 0.30 at 131. Read by lookahead.end_kinetic.
  stop_reference_decel: 0.534

aecms:
  # The fair rival of predictive: the same feedback law with a fixed beta_hat = beta0 and no
  # prediction.
  beta0: 2.8

dp:
  # SoC grid of the backward DP (fractions): the whole usable window of vehicle.yaml (0.3-0.9);
  # a narrower grid constrains DP more than the ECMS and it stops being a lower bound.
  # soc_step: the coarsest step (0.1 % halved until) at which halving it again changes DP's
  # fuel by < 0.1 % on every scenario road and every real drive of test/data/drives
  # (a numerical-convergence criterion, test/core/ems/test_dp_resolution.py). 0.1 % failed it
  # on the Chablais drive (0.82 %), when the lowest finite node of the cost-to-go still climbed
  # one grid step per standstill sample (DP saw the lower window as infeasible over its long
  # stops, charged early for nothing and lost 0.66 % to beta_opt); 0.05 % halved that climb and
  # changes by <= 0.03 % when halved again. The backward pass now carries the feasible floor
  # per stage (docs/design_decisions.md "The DP's floor at standstill"): 0.1 % is then within
  # 0.01 % of 0.05 % on Chablais (1388.74 / 1388.66 g), and 0.05 % moved on no case.
  soc_min: 0.30
  soc_max: 0.90
  soc_step: 0.0005
  # Motor-torque grid (same construction as ECMS) for the DP decisions: at least the ECMS's
  # candidates (n_dp - 1 a multiple of ecms.n_candidates - 1), so that DP searches a superset
  # of what the ECMS can choose and stays a lower bound by construction (41 < 61 did not:
  # beta_opt came out below DP).
  n_candidates: 61
  # Terminal constraint SoC_T = SoC_0: "penalty" = terminal cost penalty_j_per_soc * |SoC_T -
  # SoC_0| J (exact under linear interpolation when SoC_0 lies on the grid); "hard" = terminal
  # cost infinite farther than one grid step from SoC_0 (one step so interpolation stays finite).
  terminal: penalty
  # Penalty in J of fuel energy per unit SoC (only for terminal: penalty); 1e8 J = 100 MJ per
  # unit SoC, ~40x the fuel energy a 6 Ah / 240 V pack is worth.
  penalty_j_per_soc: 1.0e8
  # The demand is a hard constraint. Where no split is feasible at a SoC (the pack at its floor
  # on a climb), the best effort delivers the demand only by driving the engine past its
  # full-load torque: shaft work the vehicle cannot deliver. Its stage cost adds this price in J
  # per joule of that excess work, a big-M so that DP minimises undelivered work first and fuel
  # second. The dearest joule DP can deliver feasibly instead: through the pack and a lower
  # terminal SoC, penalty_j_per_soc over the pack's energy per unit SoC (6 Ah x 3600 s x
  # V_oc(30 %) 229.4 V = 4.95 MJ) = 20.2 J per J of chemical energy, over the converter (0.95)
  # and the motor's lowest full-torque efficiency (0.49 at 50 rad/s, its map): 43.5 J. Through
  # the pack charged by the engine: eq. 18's marginal fuel per J of engine work, c2 + 2 c3 P,
  # is at most 19.0 up to the engine's 130 kW, over that chain both ways (0.49 x 0.95 each,
  # battery losses aside): ~91 J. 1e3 is ~10x the dearest, so no trade of fuel or terminal SoC
  # buys a joule of shortfall, and J stays below 1e12 J (the cost-to-go kernel's margin) up to
  # 1 GJ of undelivered work.
  shortfall_j_per_j: 1.0e3
  # Where that price applies. avoidable: only at the samples where some SoC of the DP grid has
  # a feasible split (a path could have avoided the shortfall there); at a sample where no grid
  # SoC has one, every path goes short, the best effort's size depends only on the SoC (the
  # pack's power limit through V_oc and R), and its stage cost is its fuel alone, as the ECMS
  # books a best effort (candidates.choose_index: no price on the shortfall). So DP does not
  # buy SoC at up to 1e3 J per J to shrink overload no path avoids. every: the price at every
  # shortfall sample (the real-drive figures of docs/results.md marked with it). Criteria,
  # measured (docs/results.md "Real drives"): (1) every DP figure on the routes and the flat and
  # closed scenarios unchanged to the last digit (none has such a sample): met; (2) DP <=
  # ecms-opt on the real drives: met (Munich and Regensburg have 8 and 2 such samples: DP 0.29 /
  # 1.15 % below ecms-opt, 3.6 / 3.5 % above with every); (3) the look-ahead table re-run: one
  # seed of one case moved (scenario 2 descent, seed 1: gap to DP +1.746 -> +1.748 %; the plans
  # at 1800 s of seed 1 on both descents, whose predicted speed has such samples, moved their
  # beta_hat), every other row to every digit.
  price_shortfall: avoidable

lookahead:
  # keep_reserve: the plan keeps aecms-terrain's reserve (feedback.terrain_reserve_s, the same
  # floor, feedback.terrain_reserve_soc): its end condition x_T never below soc_min + reserve,
  # and the planned SoC the feedback tracks held at that floor where the plan goes lower (the
  # plan's DP keeps the whole window). The plan itself delivers the demand (DP prices a
  # shortfall, dp.shortfall_j_per_j), but the feedback tracks it with a lag: on scenario 1
  # descent the vehicle met the climb back 6-8 pp below the plan's 38 %, at the floor. Measured
  # (`hev-ecms evaluate --scenario 1 2 --road flat descent pass rolling --strategy aecms
  # aecms-terrain lookahead lookahead-oracle --seeds 5 --horizon 900`, docs/results.md "With a
  # route preview"), shortfall samples of the worst seed without / with it: descent 102 / 22
  # and 81 / 21, pass 194 / 19 and 79 / 11 (the oracle 29 / 1, 27 / 1, 0 / 0, 0 / 0); recovered
  # share of A-ECMS's gap 83.8 -> 66.9 % and 71.3 -> 56.2 % on descent, 81.5 -> 41.8 % and
  # 74.0 -> 38.8 % on pass, flat rows unchanged (these figures were measured with the earlier
  # kick-down that counts on engine + motor, transmission.kick_down_counts_motor: true, and a
  # 55 s reserve). Kept: a gain bought with demand the vehicle cannot deliver is not a gain,
  # and both terrain-aware strategies then keep the same floor.
  keep_reserve: true
  # release_reserve_at_end: a plan whose horizon reaches the route's end (a navigation system's
  # destination, the cycle's own road offline) holds that floor in the tracked SoC only up to
  # its last sample where the engine alone cannot meet the demand (full-load torque exceeded
  # with the motor off, dp.overload_power: the motor's assist the reserve is kept for); past
  # it the plan is tracked as solved, down to its end at x_1. No number: the rule is the
  # reserve's own purpose. Measured cause (lookahead-oracle, scenario 1 descent, last plan from
  # t = 2700 s, 86.37 % -> 70.00 % as planned): the plan dips to 32.6 % before recharging on
  # the last 200 s, the floor held the tracked SoC at 55.46 % and the vehicle at 42-53 %, and
  # the plan's own recharge then ended the trip at 75.70 %; with the release 71.84 % (docs/
  # results.md "With a route preview", both runs of the table's command; measured with the
  # earlier engine + motor kick-down and the 55 s reserve).
  release_reserve_at_end: true
  # ceiling_spare: the SoC the feedback tracks before a ceiling contact of the plan (a run of
  # samples where the plan sits within one grid step of soc_max and throws regeneration away:
  # the most-charging split that burns no fuel would end above soc_max; what it would have
  # added beyond the plan's own step is thrown away, from the plan's SoC and the powertrain's
  # model, no number). A vehicle below the plan before such a contact regenerates what the plan
  # throws away there and ends the contact at the plan's SoC, so following the plan there with
  # the engine buys nothing (scenario 2 descent, lookahead seed 0, t = 141-164 s: 62.6 % with
  # the plan ~9 pp above, 11.5 g burnt charging the pack the descent then filled anyway).
  #   none: the plan as solved (with the reserve above);
  #   thrown_away: the plan less spare(k), the SoC thrown away from sample k up to the end of
  #     its next contact (0 past the last), never below the window's bottom (nor the reserve
  #     floor where it is held);
  #   no_rise: min(plan, SoC now) before the plan's first contact (the simplest rival).
  # Criterion, written before measuring (the table's command, `hev-ecms evaluate --scenario 1 2
  # --road flat descent pass rolling --strategy aecms aecms-terrain lookahead lookahead-oracle
  # --seeds 5 --horizon 900`, the same code with each value): kept if lookahead's mean gap to
  # DP over the eight cases is no worse than with none and no case's worst-seed shortfall count
  # grows (lookahead-oracle reported, not chosen on).
  # Measured 2026-12-25 01:42-01:44 UTC (load 1.5-3.1, the same code, config copies): mean gap
  # over the eight cases none +2.603 %, thrown_away +2.595 %, no_rise +2.569 %; only the two
  # descents move (none / thrown_away / no_rise: scenario 1 +2.843 / +2.809 / +2.717 %, worst
  # seed 24 / 23 / 24 shortfall samples; scenario 2 +3.458 / +3.430 / +3.316 %, 22 / 21 / 22);
  # the other 6 x 5 runs and every lookahead-oracle run equal to every digit. Both pass; the tie
  # broken after measuring by the criterion's own figure, the mean gap: no_rise. Why the rule
  # from the plan's own solve does less: a plan on the predicted speed throws away less than
  # the true descent does (scenario 2 seed 0, the plan from 0 m peaks at 89.60 % for one
  # sample and throws nothing away; the vehicle still ends that descent at the ceiling).
  ceiling_spare: no_rise
  # lookahead / lookahead-oracle: at every update, the DP of `dp` (same stage cost, terminal
  # penalty; its own grids, below) over the next H s on the predicted (or true) speed and the route
  # preview's slope at the predicted distance; the feedback tracks its SoC trajectory (along
  # distance), beta_hat is its costate at the SoC now. The horizon's end condition is not a free
  # parameter: the SoC the terrain reference of aecms-terrain gives at the horizon's end, x_1 - rho
  # m g (h_end - h_low) / E with h_low the lowest altitude of the preview from the horizon's end to
  # the end of the route (the potential energy the rest of the route can still bring back), clipped
  # to the window; with end_kinetic (below) also less the stop recovery of the plan's end speed.
  # soc_step and n_candidates: the SoC grid and the motor-torque grid of that DP
  # (dp.soc_step / dp.n_candidates are the reference's resolution; the plan is not a bound, it is
  # what the feedback tracks, so what counts is the run).
  # Criterion (closed loop; a numerical-convergence criterion over every case, as dp.soc_step's
  # is): the cheapest plan whose SoC-corrected gap to DP of lookahead-oracle (deterministic), H =
  # 900 s, is no more than 0.060 pp above that of the plan on 0.001 with 61 candidates on each
  # of eight cases, scenarios 1 and 2 on flat, rolling, pass and descent (`hev-ecms evaluate
  # --scenario 1 2 --road flat descent pass rolling --strategy lookahead-oracle --horizon 900`,
  # config copies); 0.060 pp is what refining that plan to 0.0005 moves it on scenario 1
  # descent (+1.946 -> +2.006 %): the plan's own grid error. Measured 2026-12-24 (gap moves
  # against 0.001/61: scenario 1 descent first, then the largest move on the other seven):
  #   0.002 / 61: -0.116, +0.022    0.0025 / 61: -0.090, +0.025    0.003 / 61: -0.145, +0.025
  #   0.004 / 61: -0.215, +0.040    0.005 / 61: -0.180, +0.099 (pass; s2 pass +0.073)
  #   31 candidates (a subset of the ECMS's 61): 0.001 -0.046, +0.155; 0.002 -0.110, +0.161;
  #   0.0025 -0.071, +0.151; 0.005 -0.019, +0.230 (always scenario 1 / 2 on pass, +0.14-0.23:
  #   the climb needs the finer torque grid, at any SoC grid).
  # Scenario 1 descent admits every plan tried (a coarser plan is no worse there); pass rejects
  # the 31-candidate plans and 0.005; 0.004 / 61 passes (largest move +0.040 pp, scenario 1
  # pass), the cheapest that does: CPU per plan 34-54 ms against 85-127 ms on 0.001, 0.40-0.57
  # of it pair by pair (`python -m benchmarks lookahead --soc-step S --n-candidates N`, load
  # 0.3-1.7); 27.6-27.7 ms compiled median on later kernels, the same plan (load 1.0, against
  # 30.5-31.8 ms before them in turn; docs/results.md "Where the plan's time goes"); 29.7-31.2
  # ms with the engine-alone kick-down, 45-50 ms in the shared machine's slow phases (2026-12-25,
  # load 1.9; docs/results.md "The plan's time with the engine-alone kick-down"); serial: its
  # backward pass on both CPUs gained 0-20 % in the fast state and lost up to 15x under load
  # (docs/results.md "Both CPUs for the backward pass"); 21.8-23.4 ms with the battery step
  # without divisions and one check per run of cells (2026-12-25, load 2.9-4.2, against
  # 28.6-30.0 ms before in turn; docs/results.md "The plan's time without the battery step's
  # divisions"). The check,
  # not used to choose: `lookahead` over 5 seeds moves by -0.087 ...
  # +0.067 pp (scenario 2 descent just over the 0.060 pp), refining to 0.0005 by -0.022 ...
  # +0.032 pp.
  # The grid holds 70 % (the initial SoC) as a node. `lookahead` over 5 seeds with it: docs/
  # results.md "With a route preview". The plan's time step is the cycle's (a 2 s step fails
  # even the plan's own fuel, +15 %: docs/results.md).
  # Re-checked with the engine-alone kick-down and the 15 s reserve (2026-12-25 02:40 UTC, the
  # same command, one config copy per grid): moves against 0.001 / 61 on the eight cases
  # 0.004: -0.006 ... +0.044 pp (scenario 1 descent), 0.005: -0.008 ... +0.068 pp (scenario 1
  # descent, over 0.060): 0.004 is still the cheapest that passes (31 candidates not re-run).
  soc_step: 0.004
  # replan_s: the period of re-plans between updates (0: none). The prediction (and the
  # paper's chain) stays every H s, its update period (the paper's section on it); every
  # replan_s s within an update the plan is solved again from the MEASURED SoC at the distance
  # travelled, on the rest of that update's speed (its Markov prediction for lookahead, the
  # true remainder for lookahead-oracle) to the same horizon end, with the end condition of
  # the plan (above) at the distance that rest reaches (the route's end where it lies within),
  # and the feedback tracks that plan and its costate (model-predictive control: the plan
  # refreshed from the measured state). Cause it answers: between updates the vehicle drifts
  # from a plan solved once (lookahead-oracle, the plan on the true next H s, ends the trip
  # 3-6 pp from x_1: scenario 1 flat 67.56 %, pass 71.71 %, scenario 2 pass 76.45 %).
  # Criterion, written before measuring (tuned on ONE case, lookahead-oracle on scenario 1
  # descent, `hev-ecms evaluate --scenario 1 --road descent --strategy lookahead-oracle
  # --horizon 900`, config copies, the periods 150, 120, 90, 60, 30 s): the longest period (the
  # fewest plans) at which its terminal SoC is within +-1 pp of 70 %, its gap to DP no more than
  # 0.05 pp above that without re-plans and its shortfall samples no more. Validated on the
  # table's command (`hev-ecms evaluate --scenario 1 2 --road flat descent pass rolling
  # --strategy aecms aecms-terrain lookahead lookahead-oracle --seeds 5 --horizon 900`): kept on
  # only if lookahead and lookahead-oracle end within +-1 pp of 70 % on every route (+-0.5 pp on
  # flat), with a mean gap to DP on no road more than 0.05 pp above that without re-plans and
  # no more shortfall samples; else 0.
  # Measured 2026-12-25 03:34-03:40 UTC (load 0.7-3.2, config copies). Tuning case, terminal
  # SoC / gap / shortfall: without 67.52 % / +0.453 % / 3; 150 s 70.64 / +0.722 / 0; 120 s
  # 70.22 / +0.795 / 0; 90 s 70.71 / +0.809 / 0; 60 s 71.28 / +0.489 / 0; 30 s 70.88 / +0.377
  # / 0: 30 s. Validation with 30 s fails (docs/results.md "Re-plans between updates"):
  # lookahead-oracle ends within the band on scenario 1's four roads only (scenario 2 72.42 %
  # flat, 75.08 / 68.51 / 72.57 % pass / descent / rolling: its last 41 s lie past the last
  # 900 s horizon), and lookahead's mean gap grows by 0.18-0.43 pp on flat, rolling and
  # scenario 1 pass (both descents gain 0.07 / 0.71 pp). So 0: the update's plan alone.
  # Re-measured with end_kinetic (below) on, 2026-12-25 07:24-07:26 UTC: the oracle
  # within +-1 pp on 7 of 8 cases (both flat within +-0.5: 69.96 / 69.99 %), not scenario 2
  # pass (75.03 %); lookahead's mean gap +0.17-0.42 pp worse on flat, rolling and scenario 1
  # pass: fails again, 0.
  replan_s: 0
  # n_candidates: a subset of the ECMS's grid (ecms.n_candidates - 1 a multiple of it minus 1),
  # so the plan decides among what the ECMS can do; 61, the ECMS's own (31 failed, above).
  n_candidates: 61
  # end_kinetic: the plan's end condition also leaves room for the kinetic energy the rest of
  # the trip brings back: x_T = x_1 - [rho m g (h_end - h_low) + E_rec(v_end)] / E, clipped to
  # the window (never below the reserve's floor where it is kept), E_rec the stop recovery of
  # feedback.stop_reference_decel and v_end the speed the plan was solved on at the horizon's
  # end (the Markov-predicted one for lookahead, the true one for lookahead-oracle): a vehicle
  # moving there stops later (at the destination at the latest) and its braking charges the
  # pack by E_rec. A plan that reaches the route's end stops there: x_T = x_1 as without it.
  # Criterion, written before measuring (the table's command, `hev-ecms evaluate --scenario 1 2
  # --road flat descent pass rolling --strategy aecms aecms-terrain lookahead lookahead-oracle
  # --seeds 5 --horizon 900`, main's code against this one's; no tuned number): kept on if for
  # both lookahead (5-seed means) and lookahead-oracle the mean |terminal SoC - 70 %| over the
  # eight cases is smaller than without it, no road's mean gap to DP (both scenarios, every
  # seed) more than 0.05 pp above that without it (the issue's tolerance for the flat roads),
  # and no case's worst-seed shortfall count grows; every case reported either way.
  # Measured 2026-12-25 06:18-06:20 UTC (load 1.7-5.6; off reproduces docs/figures/evaluate/
  # lookahead_engine_alone/evaluate.csv in every column but compute time), terminal SoC
  # off -> on (lookahead 5-seed mean / lookahead-oracle), scenario 1 then 2:
  #   flat     71.91 -> 69.03, 71.81 -> 71.94 / 67.56 -> 67.75, 71.87 -> 69.95
  #   descent  67.84 -> 67.84, 67.10 -> 66.06 / 67.52 -> 67.52, 65.08 -> 62.43
  #   pass     75.39 -> 73.66, 80.39 -> 80.39 / 71.71 -> 71.69, 76.45 -> 76.45
  #   rolling  71.40 -> 68.28, 72.12 -> 71.19 / 66.74 -> 67.29, 71.99 -> 70.04
  # mean |SoC - 70 %| 3.508 -> 3.246 pp (lookahead), 3.140 -> 2.904 pp (oracle); mean gap to
  # DP per road, lookahead / oracle: flat -0.059 / -0.080 pp, pass -0.053 / -0.056, rolling
  # -0.050 / -0.055, descent +0.013 / +0.016 (scenario 2 descent the one case that ends
  # further from 70 %); worst-seed shortfall samples unchanged on every case. Passes: on.
  # What it leaves (docs/results.md "The plan's end condition and the stop it leaves"): the
  # vehicle's drift from the plan within a horizon (lookahead-oracle ends its last plan of
  # scenario 1 flat 2.4 pp below it, scenario 2 pass 7.6 pp above the plan's end at 3600 s),
  # and the plan over the route's last samples throws regeneration away (friction braking to
  # end at x_1) where a vehicle above it regenerates at any beta > 0.
  end_kinetic: true
  # replan_final_s: the period of re-plans (replan_s, above) within an update whose plan
  # reaches the route's end (its horizon holds the destination; 0: replan_s there too). Only
  # the last horizon re-plans from the measured SoC, so the drift from the plan is corrected
  # where the trip's end is planned and nowhere else (where replan_s cost lookahead 0.17-0.42 pp
  # of gap). The period is replan_s's own tuning (30 s, lookahead-oracle on scenario 1
  # descent), not tuned again.
  # Criterion, written before measuring (the table's command, `hev-ecms evaluate --scenario 1 2
  # --road flat descent pass rolling --strategy aecms aecms-terrain lookahead lookahead-oracle
  # --seeds 5 --horizon 900`, 0 against 30 s, config copies): kept on only if (i) the mean
  # |terminal SoC - 70 %| over the eight cases falls for both lookahead (5-seed means) and
  # lookahead-oracle, (ii) no road's mean gap to DP (both scenarios, every seed) is worse by
  # more than 0.05 pp, (iii) no case's worst-seed shortfall count grows, (iv) the SoC stays
  # inside 30-90 %; every case reported either way.
  # Measured 2026-12-25 08:38-08:41 UTC (load 2.0-4.0, config copies, against docs/figures/
  # evaluate/lookahead_engine_alone/evaluate.csv, which both off reproduce), terminal SoC off ->
  # 30 s (lookahead 5-seed mean / lookahead-oracle), then with extend_to_end (below) too:
  #   s1 flat     69.03 -> 69.03 -> 69.03 / 67.75 -> 69.93 -> 69.93
  #   s1 descent  67.84 -> 67.84 -> 67.84 / 67.52 -> 70.88 -> 70.88
  #   s1 pass     73.66 -> 73.66 -> 73.66 / 71.69 -> 70.90 -> 70.90
  #   s1 rolling  68.28 -> 68.28 -> 68.28 / 67.29 -> 70.17 -> 70.17
  #   s2 flat     71.94 -> 72.24 -> 72.24 / 69.95 -> 69.95 -> 70.09
  #   s2 descent  66.06 -> 69.15 -> 69.15 / 62.43 -> 62.43 -> 68.65
  #   s2 pass     80.39 -> 78.41 -> 78.41 / 76.45 -> 76.45 -> 73.28
  #   s2 rolling  71.19 -> 70.09 -> 70.09 / 70.04 -> 70.04 -> 70.94
  # mean |SoC - 70 %| lookahead 3.245 -> 2.513 pp, oracle 2.904 -> 2.016 (-> 0.962 with
  # extend_to_end); mean gap to DP per road, lookahead: flat +0.131 pp (scenario 2 +0.725 ->
  # +0.987 %: the re-plans solve again on the same Markov prediction of the rest), descent
  # -0.042, pass -0.211, rolling +0.014; oracle flat +0.009, descent +0.077, pass -0.080,
  # rolling +0.020 (with extend_to_end -0.027 / -0.294 / -0.361 / -0.006); worst-seed
  # shortfall counts unchanged. lookahead's scenario 1 plans never reach the route's end (the
  # plan from 2700 s ends where its predicted speed has driven, short of it), so nothing
  # changes there. Fails (ii) on lookahead's flat road (+0.131 pp, with or without
  # extend_to_end) and alone on the oracle's descent (+0.077 pp): 0.
  # Second criterion, written before measuring (the period tuned on ONE case, lookahead on
  # scenario 2 flat, where 30 s failed: `hev-ecms evaluate --scenario 2 --road flat --strategy
  # lookahead --seeds 5 --horizon 900`, config copies with extend_to_end on, the periods 60,
  # 90, 120, 150, 300 s): the shortest period whose 5-seed mean gap to DP is no more than
  # 0.05 pp above that without these re-plans (+0.725 %) and whose mean |SoC_T - 70 %| is no
  # larger (1.94 pp); none: stays 0. Validated on the table's command with the four parts of
  # the criterion above (extend_to_end on in the "on" arm).
  # Measured 2026-12-25 08:52-08:56 UTC (load 4.6-12.2), 5-seed mean SoC_T / gap to DP:
  # 60 s 72.07 % / +0.968 %, 90 s 74.87 / +0.879, 120 s 73.87 / +0.864, 150 s 71.94 / +0.858,
  # 300 s 72.42 % / +0.663 % (the seeds 69.69-81.57 %): none both within +0.05 pp of the gap
  # and no further from 70 % (300 s meets the gap, ends 2.42 pp off): 0, not validated.
  replan_final_s: 0
  # extend_to_end: an update whose horizon ends less than one update period before the trip's
  # end plans to the trip's end (lookahead-oracle: the true speed to the end; lookahead keeps
  # the prediction's horizon), so the last full plan holds the destination (x_T = x_1 there)
  # instead of leaving the last samples to a short plan from a SoC that plan did not aim at
  # (scenario 2: updates at 0, 900, 1800, 2700 and 3600 s of 3641). Criterion: that of
  # replan_final_s (above), measured with it and without.
  # Measured with replan_final_s 0 (the same run's table): lookahead unchanged on every case
  # (it keeps its horizon), so (i) fails; the oracle's scenario 2 flat 69.95 -> 69.55 %,
  # descent 62.43 -> 65.04, pass 76.45 -> 74.02, rolling 70.04 -> 70.28 % (mean |SoC - 70 %|
  # 2.904 -> 2.355 pp), every road's mean gap lower (flat -0.040, descent -0.016, pass -0.217,
  # rolling -0.011 pp) but scenario 2 pass's shortfall 0 -> 1 sample (iii). With
  # replan_final_s 30 the figures above (the oracle's mean |SoC - 70 %| 0.962 pp, within the
  # band on 6 of 8 cases, not scenario 2 descent / pass): fails on lookahead's flat gap. Off.
  extend_to_end: false
  # costate: the beta_hat the feedback adds kp (x_plan - SoC) to.
  #   update: the plan's costate at the SoC of its update, for the whole plan (beta_hat);
  #   along_plan: the plan's costate at each of its samples at the planned SoC (-dJ_k/dSoC over
  #     V_oc(x_plan) Q 3600, clipped to ecms.beta_limits as beta_hat is; beta_hat where it has
  #     no finite cell), read along distance as x_plan is: beta(t) = lambda_plan(s(t)) +
  #     kp (x_plan(s(t)) - SoC(t)). Cause it answers: one constant beta_hat is the costate at
  #     the update only, while the DP's varies along the plan (V_oc and R depend on SoC, the
  #     window binds on hills), and the vehicle drifts from the plan within a horizon
  #     (lookahead-oracle's last plan of scenario 1 ends at 70.00 % as planned, the vehicle at
  #     67.56 / 67.52 / 71.71 / 66.74 % flat / descent / pass / rolling, kp e ~ 0.45 only).
  # Criterion, written before measuring (the table's command, `hev-ecms evaluate --scenario 1 2
  # --road flat descent pass rolling --strategy aecms aecms-terrain lookahead lookahead-oracle
  # --seeds 5 --horizon 900`, update against along_plan, config copies, the same code; no
  # tuned number): kept on only if (i) the mean |terminal SoC - 70 %| over the eight cases
  # falls for both lookahead (5-seed means) and lookahead-oracle, (ii) no road's mean gap to DP
  # (both scenarios, every seed) is worse by more than 0.05 pp, (iii) no case's worst-seed
  # shortfall count grows; every case reported either way.
  # Measured 2026-12-25 11:53 UTC (load 2.6-2.9, config copies; update reproduces docs/figures/
  # evaluate/lookahead_engine_alone/evaluate.csv in every column but compute time), terminal
  # SoC update -> along_plan (lookahead 5-seed mean / lookahead-oracle), scenario 1 then 2:
  #   flat     69.03 -> 68.49, 71.94 -> 72.96 / 67.75 -> 70.74, 69.95 -> 70.26
  #   descent  67.84 -> 67.77, 66.06 -> 69.44 / 67.52 -> 70.20, 62.43 -> 70.70
  #   pass     73.66 -> 72.04, 80.39 -> 80.40 / 71.69 -> 70.99, 76.45 -> 74.88
  #   rolling  68.28 -> 70.64, 71.19 -> 71.95 / 67.29 -> 69.15, 70.04 -> 69.77
  # mean |SoC - 70 %| 3.245 -> 2.787 pp (lookahead), 2.904 -> 1.106 pp (oracle); mean gap to
  # DP per road, lookahead / oracle: flat +1.021 / +0.271 pp, rolling +0.744 / +0.175, pass
  # +0.321 / -0.153, descent +0.071 / -0.371; worst-seed shortfall samples 4 / 3 -> 0 / 0 on
  # both descents, the oracle's scenario 1 pass 0 -> 1. Fails (ii) and (iii): update. The
  # plan's costate rises along each horizon (the oracle's plan from 900 s on scenario 1 flat:
  # 2.50 at the update, 2.99 over its last 40 %, the same on the grids 0.002 and 0.001), and
  # following it costs fuel even on the true speed (docs/results.md "The plan's costate along
  # it, measured and not kept").
  costate: update
  # kp: the feedback's gain around the plan, beta = beta_hat + kp (x_plan(s) - SoC) (null:
  # feedback.kp, 20, tuned for the constant SoC reference of the other feedback strategies).
  # Cause it answers: the vehicle drifts from its plan within a horizon while kp e stays small
  # (lookahead-oracle's last plan of scenario 1 flat ends at 70.00 % as planned, the vehicle at
  # 67.56 %, kp e ~ 0.45); a plan's SoC is a trajectory to track, not a set point to hover at.
  # Criterion, written before measuring. Tuned on ONE case, lookahead-oracle on scenario 1 pass
  # (`hev-ecms evaluate --scenario 1 --road pass --strategy lookahead-oracle --horizon 900`,
  # config copies), kp in {5, 10, 20, 40, 80, 160} (feedback.kp's own grid, doubled once more
  # upwards): the kp whose terminal SoC is nearest to 70 % among those whose gap to DP is no
  # more than 0.05 pp above that at 20 and whose shortfall samples are no more (the smaller kp
  # on a tie). Validated on the table's command (`hev-ecms evaluate --scenario 1 2 --road flat
  # descent pass rolling --strategy aecms aecms-terrain lookahead lookahead-oracle --seeds 5
  # --horizon 900`, null against the kp chosen): kept only if (i) the mean |terminal SoC -
  # 70 %| over the eight cases falls for both lookahead (5-seed means) and lookahead-oracle,
  # (ii) no road's mean gap to DP (both scenarios, every seed) is worse by more than 0.05 pp,
  # (iii) no case's worst-seed shortfall count grows; else null.
  # Measured 2026-12-25 12:02 UTC (load 5.1, config copies), terminal SoC / gap to DP /
  # shortfall samples: kp 5 75.51 % / +0.711 % / 2; 10 73.09 / +0.541 / 1; 20 71.69 / +0.616
  # / 0 (the table's figures); 40 71.45 / +0.976 / 1; 80 71.27 / +1.537 / 1; 160 71.12 %
  # / +2.153 % / 0. Only 20 keeps both the gap (+0.666 % at most) and the shortfall count (10
  # has the smaller gap and one shortfall sample): 20, feedback.kp's own, so null and nothing
  # to validate. A tighter gain moves the terminal SoC little (71.69 -> 71.12 % at 8x) and
  # costs fuel fast.
  kp: null
  # A plan whose DP offers a braking sample only what an ECMS does there at any beta >= 1 (the
  # feasible fuel-free split of the highest next SoC) was measured with the same criterion and
  # removed: mean |SoC - 70 %| 3.245 -> 4.793 pp (lookahead), 2.904 -> 3.346 pp (oracle), pass
  # +0.631 pp of gap (docs/results.md "Re-plans on the final approach and a plan the ECMS can
  # follow when braking").
