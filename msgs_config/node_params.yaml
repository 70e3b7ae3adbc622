# Parameters of railsim-node (ROS 2 params-file form). Use:
#   railsim-node --ros-args --params-file msgs_config/node_params.yaml [-p name:=value ...]
# `ros2 param describe /railsim_node <name>` (full ROS installs) shows each description and range.
# Physical values left out here default to the scenario file's (msgs_config/scenarios/paper_2014.yaml).
railsim_node:
  ros__parameters:
    scenario_file: ""                 # "" = the paper's case
    scenario_set: ""                  # extra KEY=VALUE overrides separated by ';'
    # physical parameters: uncomment to override the scenario file (checked by the core; a change
    # at run time applies at the next ~/reset). The values shown are the paper's.
    # speed_kmh: 100.0                  # (0, 500]
    # flats: "[{length_m: 0.1, angle_deg: 0.0, shape: sharp}]"   # '[]' = round wheel
    # irregularities: "[]"              # e.g. "[{type: dip, position_m: 3.0, length_m: 0.3, depth_m: 1.0e-3}]"
    # car_body_mass_kg: 8743.0          # sets the static wheel load (100 kN with the paper's chain)
    # contact_mass_kg: 110.7
    # dt_s: 1.0e-6                      # [1e-8, 1e-3]
    # duration_s: 0.12                  # 0 = run until stopped
    # output_rate_hz: 10000.0           # sample topics
    # field_rate_hz: 2000.0             # rail/sleeper profile and markers
    # stepping
    real_time_factor: 1.0             # sim s per wall s; 0 = as fast as possible
    chunk_period_s: 0.1               # [0.01, 0.5]
    start_paused: false               # true: wait for ~/resume or ~/step
    exit_on_done: true
    exit_ack_timeout_s: 5.0           # at the end, wait this long for reliable subscribers' acknowledgements
    topic_map: ""                     # "" = msgs_config/topics.yaml
    instruments_file: ""              # wayside instruments, e.g. msgs_config/instruments.yaml; "" = none
    # recording (railsim_node.recording, issue 4)
    record_path: "recordings/{scenario}-{utc}.mcap"   # "" = off
    record_topics: ""                 # comma-separated; "" = all
    record_compression: zstd
    record_split_size_mb: 0.0
    record_split_duration_s: 0.0
    record_flush_interval_s: 1.0
    # 3D view (railsim_node.viz, issue 6)
    rerun: "save"                     # off | save | spawn | connect | serve, e.g. "spawn,save"; save: .rrd beside the recording
    rerun_path: ""
    rerun_url: ""
    rerun_bind: "127.0.0.1:9876"      # where spawn's viewer / serve's gRPC server listen
    rerun_scale: 50.0                 # exaggeration of vertical displacements in the 3D scene
    rerun_calm_every: 1               # away from impacts log every n-th snapshot (1 = all)
