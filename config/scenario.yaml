# Driving scenarios and their roads (read by hev_ecms_ros.core.scenario.load_scenario_config).
# Unknown or missing keys and out-of-range values are rejected with a message naming the key.
#
# Roads: the paper's test scenarios run on the standard cycles WITHOUT slope (paper section 5.1
# names only the cycles; its Table 2 figure of 4.41 L/100 km fits a flat road); the +-10 deg
# random slope is the Markov DATABASE's (paper section 2.1.1). `--road closed` selects the
# road stress case below instead of the flat road.

# The database's random road: slope piecewise constant over segments of random length in
# travelled distance, blended by a raised cosine centred on each segment boundary. The paper
# (Zhao, Lv, Hofman 2019, section 2.1.1) revises WLTP3 "using random slope information within
# -10 deg to 10 deg"; the segment lengths and the blend are our assumptions (the paper does
# not give them; docs/design_decisions.md).
road:
  segment_length_min: 100.0   # m, our assumption
  segment_length_max: 500.0   # m, our assumption
  slope_min_deg: -10.0        # deg, paper section 2.1.1
  slope_max_deg: 10.0         # deg, paper section 2.1.1
  blend_length: 50.0          # m, our assumption; must not exceed segment_length_min

# The road stress case (`--road closed`, core.cycles.ClosedRoad): a closed road, i.e. the
# altitude at the end of the trip equals the altitude at its start exactly, so the trip neither
# gains nor spends potential energy overall. Its grade along the road is a sum of cosines of
# the travelled distance whose wavelengths are the whole fractions L/m of the trip length L
# lying in [wavelength_min_m, wavelength_max_m], all with one amplitude (assumption: a flat
# grade spectrum inside the band) and seeded uniform random phases; the amplitude is set so
# that the steepest point of the trip is exactly the design maximum grade (a stress case: the
# road uses its whole design range once; the rest of it is gentler).
closed_road:
  # %, rise/run. AASHTO "A Policy on Geometric Design of Highways and Streets" (the Green Book),
  # table of maximum grades for rural and urban freeways: level 3-4 %, rolling 4-5 %,
  # mountainous 5-6 % (design speed 50-70 mph); 6 % = mountainous terrain at 50-60 mph, the
  # steepest freeway grade it lists. Our assumption: a passenger-car cycle that reaches
  # 131 km/h (WLTC3b) drives on roads of freeway standard at most this steep.
  max_grade_pct: 6.0
  # m, shortest wavelength of the altitude profile. Derived from the Green Book's crest
  # vertical curve for stopping sight distance at 100 km/h (~60 mph, the design speed of the
  # 6 % row): SSD = 2.5 s * v + v^2 / (2 * 3.4 m/s^2) = 185 m, K = SSD^2 / 658 = 52 m per %
  # (eye height 1.08 m, object 0.60 m). One cosine of amplitude 6 % and wavelength lambda
  # changes grade by at most 2*pi*6 %/lambda per metre; requiring no more than 1 % per K metres
  # gives lambda >= 2*pi*6*52 m = 1960 m, rounded to 2000 m.
  wavelength_min_m: 2000.0
  # m, longest wavelength: our assumption (slower altitude changes are terrain, not road
  # profile); a trip shorter than this still gets its longest whole fraction L/1 >= 2000 m.
  wavelength_max_m: 10000.0
  # Road seed of a cycle that has no seed of its own (standard cycles, cycle files); the
  # scenarios use their own seeds below.
  seed: 3

# The Markov database (paper section 2.1.1): WLTC3 on the random road. Its seed differs from
# the scenario seeds so that the predictor's prior is not the scenario's own road.
database:
  cycle: wltc3b
  seed: 2019

# The paper's two test scenarios (section 5.1). `seed` is the seed of the scenario's closed
# road (`--road closed`); the default flat road has no seed.
scenarios:
  1:
    cycles: [wltc3b, wltc3b]          # 3600 s
    seed: 1
  2:
    cycles: [wltc3b, nedc, jn1015]    # 3640 s (the paper rounds to 3600 s)
    seed: 2

initial_soc: 0.70   # -, paper section 5.1 ("an initial SoC of 70%")
