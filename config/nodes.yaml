# ROS 2 node parameters (the `--params-file` format: <node_name>: ros__parameters: {...}).
# Read by hev_ecms_ros.nodes.params.resolve_defaults() as the defaults every node declares;
# `--ros-args -p name:=value` and a node's own `--name value` options override them.
# Every key must be declared by its node (ParamSpec with range), unknown keys are rejected.
# Every parameter is read-only: a node reads it when it starts, so a runtime set_parameters is
# refused instead of accepted and ignored. Every node also declares wait_readers/wait_writers,
# the start-up handshake the launcher sets (hev_ecms_ros/graph.py).
# use_sim_time: on in the nodes whose class sets HevNode.USES_SIM_TIME (predictor, recorder,
# Foxglove bridge), off in the others (their logic keys on message stamps), unless given on
# the command line.
# Use scalars and non-empty lists only: rcl reads an empty list [] as "not set".

replay_node:
  ros__parameters:
    bag: ""                  # rosbag2 directory (metadata.yaml + .mcap) or a bare .mcap file
    rate: 1.0                # timed playback speed factor (like `ros2 bag play --rate`)
    lockstep: false          # publish sample k+1 only after /hev/battery reported sample k
    clock_hz: 40.0           # /clock publication rate of timed playback (ros2 bag play: 40 Hz)
    sample_period_s: 1.0     # the model grid the pacer groups a bag of any GNSS rate onto
    expected_subscribers: 0  # wait until each GNSS publisher has this many subscriptions
    wait_timeout_s: 30.0     # wall time allowed for the start-up wait (endpoints, ready nodes)
    ready_nodes: ""          # node,...: wait for their ready: true on /diagnostics (launcher sets it)
    lockstep_timeout_s: 120.0 # wall time allowed per lock-step sample while a node is busy (a beta update)
    resend_after_s: 1.0      # an unanswered lock-step sample is sent again after this (wall s)
    stall_timeout_s: 5.0     # unanswered this long while no node is busy: a stall, exit 1
    heartbeat_timeout_s: 2.5 # a ready node silent this long on /diagnostics (1 s heartbeat) is busy
    graph_check: true        # end the run (exit 3) when a second graph joins our namespace or the recorder reports its data
    graph_settle_s: 0.0      # watch the node list this long before playing (launcher: 3.5 on a shared domain)
    start_delay_s: 0.2       # wall time between matching and the first message
    route: ""                # route file (GPX, CSV) published once on /hev/route_preview (launch --route)
    route_preview: false     # publish the bag's own road on /hev/route_preview (launch sets it for lookahead)
    trim_period_s: 60.0      # s, wall clock: malloc's free heap pages back to the kernel (malloc_trim; 0 = never): reading the bag as it plays, the heap's free space grew 2.7 -> 3.9 MB over a 24 h soak (docs/reliability.md, "Soak")

history_node:
  ros__parameters:
    horizon_s: 900.0         # H: a history window every H s of drive time (launch --horizon)
    sample_period_s: 1.0     # model sample period (1 Hz cycles, paper section 3); GNSS any rate
    speed_mode: norm         # norm = |ENU velocity| (speed along the road); or horizontal
    max_unpaired: 1000       # unpaired /gnss/fix or /gnss/vel messages kept while waiting
    # a fix and the velocity nearest its stamp within this are one epoch: nmea_navsat_driver
    # stamps each sentence with the clock as it reads it (GGA -> fix, RMC/VTG -> vel, one after
    # the other on the line); half the 0.1 s epoch of a 10 Hz receiver; for a faster one the
    # pairer holds it below half the observed epoch (core.onboard.pairing), so two epochs are
    # never paired. A 1 Hz receiver at 9600 baud sends a ~75-byte GGA in
    # ~78 ms: raise it there (-p pair_tolerance_s:=0.3)
    pair_tolerance_s: 0.05

predictor_node:
  ros__parameters:
    horizon_s: 900.0         # H: predicted length in s (history length: ecms.yaml history_factor)

ecms_node:
  ros__parameters:
    horizon_s: 900.0         # H: beta update period in s of drive time
    sample_period_s: 1.0     # demand sample period in s
    strategy: predictive     # update law: predictive | predictive-paper | aecms (ecms.yaml)
    predictive: true         # false: no predictions awaited, beta_hat stays ecms.yaml
                             # beta_initial (the strategy's SoC feedback still acts)
    max_buffered: 100000     # demand samples buffered while waiting for SoC / prediction
    # true: an update sample's split waits for its prediction and beta search (every split is
    # the offline run's); false (launch --live sets it): split at once with the previous
    # beta_hat, the update's beta_hat applies from the next sample
    wait_for_prediction: true

plant_node:
  ros__parameters:
    sample_period_s: 1.0     # SoC integration step in s (eq. 17)
    max_unpaired: 100000     # unpaired demands / torque splits kept while waiting

recorder_node:
  ros__parameters:
    output: ""               # rosbag2 directory to create (must not exist); "" = rosbag2_<n>
    storage_name: ""         # stem of the .mcap file; "" = directory name (ros2 bag record)
    topics: ""               # comma-separated topics to record; "" = every topic in topics.py
    flush_period_s: 0.25     # s, wall clock; a SIGKILL loses about this much (<= 0.5 s goal; measured: docs/reliability.md)
    take_period_s: 0.01      # s, wall clock: queued messages taken and written in batches (0: one callback each)
    max_bag_size: 0          # bytes: split into <name>_1.mcap, ... when a file reaches it (ros2 bag record --max-bag-size); 0 = off
    max_bag_duration: 0.0    # s of log time a file may span before the next begins (ros2 bag record --max-bag-duration); 0 = off
    trim_period_s: 60.0      # s, wall clock: malloc's free heap pages back to the kernel (malloc_trim; 0 = never): over a 24 h soak the recorder heap free space grew 6.5 -> 10.1 MB in drive hours 5-9, its live data flat (docs/reliability.md, "Soak")
    sim_time_log: false      # true: log time = sim time of the message (launch --sim-time-log)

foxglove_bridge:
  ros__parameters:
    host: "127.0.0.1"        # bind address of the WebSocket server (localhost only by default)
    port: 8765               # Foxglove's default WebSocket port (launch --foxglove [PORT]); 0 = free
    topics: ""               # comma-separated topics to serve; "" = every topic in topics.py
    discover: true           # also serve other topics that appear in the graph (/rosout, ...)
    sim_time_log: true       # log time = sim time, /clock broadcast as server time
    wait_for_client: false   # subscribe to the graph only once a Foxglove client subscribed
