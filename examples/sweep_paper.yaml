# The paper-scale sweep: both paper scenarios on the flat road (the paper's test case,
# section 5.1) x every strategy of the registry x H in {450, 900} s x 10 seeds.
#   hev-ecms sweep --spec examples/sweep_paper.yaml --out out/sweep_paper
# Strategies that do not use H run once per cycle, deterministic ones once (not per seed); the
# references ecms-opt (beta_opt) and dp run once per scenario and every run is joined to them.
cycles: [1, 2]
roads: [flat]
strategies: all
horizons: [450, 900]
seeds: 10
vehicle: [{}]
