# Driving-cycle predictor: 3-D Markov chain (paper section 2.1) and its validity check.
# Loaded by hev_ecms_ros.core.cycle_predictor.load_predictor_params; unknown or missing keys and
# out-of-range values are rejected with a message naming the key.

grid:
  # Class widths of eq. 1-2. Source: paper section 2.1.1 ("vres, ares and θres values of
  # 2.22 m/s (8 km/h), 0.2 m/s² and 0.5°").
  v_res_kmh: 8.0
  a_res_mps2: 0.2
  slope_res_deg: 0.5

generation:
  # "precise": the drawn sample's speed (the paper's wording, section 2.1.2);
  # "integrated": speed advanced by the drawn acceleration. Chosen by the compression study
  # (docs/compression_study.md): see there for the numbers behind this default.
  velocity_mode: precise
  # Candidates generated, smoothed and validated together (vectorised across candidates).
  # Try t (0-based) is column t % batch_size of batch t // batch_size, whose uniforms come from
  # np.random.default_rng(SeedSequence([seed, batch])); the first valid try wins, so the
  # result is a function of (history, horizon, seed, this file). Tuned with
  # benchmarks/bench_predictor.py (our choice, not from the paper).
  batch_size: 32

smoothing:
  # Span N of the local linear regression of eq. 9, in samples. Source: paper section 2.1.3
  # ("the present work employs N = 8 s").
  span_samples: 8

validity:
  # Relative tolerance of each criterion (MTF, mean, max and std of speed). Source: paper
  # section 2.1.3 ("15% error between the predicted speed and the reference speed").
  tolerance: 0.15
  # Candidates tried before giving up and returning the best one (our bound: the paper retries
  # without one; docs/design_decisions.md).
  max_tries: 200

history:
  # Shortest accepted history, in samples (our choice: below two minutes a 1 Hz chain has too
  # few transitions to generate anything meaningful).
  min_samples: 120

study:
  # Compression study (paper section 2.2): prediction lengths L of eq. 10 in s, and the
  # number of generations per L ("200 generations were conducted for each value of L").
  lengths_s: [180, 360, 540, 720, 900, 1080, 1260, 1440, 1620, 1800, 2700]
  generations: 200
  # Seed of the study's generations (our choice; any value reproduces its own figures).
  seed: 2019
