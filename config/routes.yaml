# Hilly routes (`--road pass|descent|rolling`, core.cycles.routes): real roads' altitude along
# distance. Each `file` (relative to this directory) is a CSV of distance_m,altitude_m made with
# tools/route_profile.py from a public GPX file; config/routes/README.md names the source, its
# licence, the processing (resampling, smoothing) with its reason, and the figures of each
# profile. `past_end` says what lies beyond the last point when a trip is longer than the route:
# `hold` (the last altitude, a level road) or `repeat` (driven again from the start; only for a
# route that ends at its start's altitude, an out-and-back).
routes:
  pass:
    file: routes/pass_santa_cruz_mountains.csv
    title: Old La Honda Road, Skyline Blvd (CA-35), CA-9 to Saratoga (California), climbed then descended
    source: Ride with GPS route 50912722, GPX file integration/src/integration/data/cptr003.gpx of github.com/mshroyer/coursepointer at 54f1e96fd2b074e69d4cbd555686384ef9af881a
    licence: MIT (coursepointer's LICENSE.txt)
    past_end: hold
  descent:
    file: routes/descent_sa_calobra.csv
    title: Ma-2141 (Mallorca) from the top down to Sa Calobra and back up, descent first
    source: Strava ride export 2018-10-16, GPX string saCalobra of Tests/GPXKitTests/Fixtures.swift of github.com/mmllr/GPXKit at e99396022ab3b0c092fd9539fadf31b5d234adaf
    licence: MIT (GPXKit's LICENSE)
    past_end: repeat
  rolling:
    file: routes/rolling_ragbrai_iowa.csv
    title: RAGBRAI 2023 Day 4 Gravel Option (Iowa), first 50 km, rolling
    source: Ride with GPS route 44842057, GPX file docs/sample-files/RAGBRAI__Day_4_Gravel_Option.gpx.gz of github.com/mshroyer/coursepointer at 54f1e96fd2b074e69d4cbd555686384ef9af881a
    licence: MIT (coursepointer's LICENSE.txt)
    past_end: hold
