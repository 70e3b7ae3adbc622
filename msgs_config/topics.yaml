# The topic map of railsim-node: every topic it publishes, its ROS type, QoS and rate.
# Read by railsim_node.ros.topics.load_topic_map() (the node, `railsim simulate --mcap` and the
# 3D view all use it, so a recording holds exactly what the node publishes). docs/ros.md has the
# same table with examples.
#
# Conventions (REP 103): SI units; frame `world` = x along the track (direction of travel),
# y to the left, z UP. The core's down-positive vertical values are negated here: every vertical
# displacement, velocity, acceleration and force below is positive UPWARDS. Every stamp is sim
# time (the node also publishes /clock; subscribers use use_sim_time:=true).
#
# Per entry:
#   name        topic; {wheel} = wheel index 0.., {sleeper} = world sleeper number (of
#               output.observed_sleepers), {layer} = soil layer 1..3 (1 = top)
#   type        ROS 2 type, pkg/msg/Type (standard packages only)
#   source      samples: one message per output sample (output.rate_hz, default 10 kHz)
#               fields:  one per whole-track snapshot (output.field_rate_hz, default 2 kHz)
#               once:    at start and after every reset / rebuild (latched)
#               node:    published by the node itself (not by MessageBuilder)
#   decimation  publish every N-th sample of the source (counted from t = 0 on the sample grid,
#               so the same samples are chosen whatever the chunking); 1 = every sample
#   enabled     false drops the topic everywhere (node, offline recording)
#   qos         reliability reliable|best_effort, durability volatile|transient_local,
#               history keep_last|keep_all, depth
frame_id: world
markers:
  vertical_exaggeration: 200.0   # marker z = displacement * this (1 mm deflection -> 0.2 m); data topics are unscaled
  sleeper_depth_m: 0.25          # drawing offsets below the rail foot (markers only)
  soil_layer_spacing_m: 0.35
topics:
  contact_force:
    # force on the wheel from the rail at wheel {wheel}, world axes, N:
    #   wrench.force.z = contact normal force (up on the wheel; 0 while the wheel is in the air)
    #   wrench.force.x = tangential (creep) force along the track
    #   force.y, torque.* = 0
    name: /railsim/wheel_{wheel}/contact_force
    type: geometry_msgs/msg/WrenchStamped
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  penetration:
    # vector.x = largest section penetration, m (positive = overlap of wheel and rail, negative = gap)
    # vector.y = contact length along the track, m (0 = no contact)
    # vector.z = 0
    name: /railsim/wheel_{wheel}/penetration
    type: geometry_msgs/msg/Vector3Stamped
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  rail_under_wheel:
    # the rail at the wheel centre (interpolated with the beam shape functions), up positive:
    # vector.x = displacement, m (negative = pressed down); vector.y = velocity, m/s;
    # vector.z = acceleration, m/s^2
    name: /railsim/wheel_{wheel}/rail
    type: geometry_msgs/msg/Vector3Stamped
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  joint_states:
    # the wheel and its 1/8-car chain. name[] / position[] / velocity[] (effort[] empty):
    #   wheel_x       world x of the wheel centre, m;        velocity = travel speed, m/s
    #   wheel_angle   rotation angle theta, rad (grows as the wheel rolls; the material point at
    #                 body angle phi touches the rail when theta == phi mod 2 pi); velocity = spin, rad/s
    #   car_body, bogie, wheelset, contact_mass   vertical displacement from the unloaded
    #                 position, m, up positive; velocity m/s up (contact_mass missing when
    #                 vehicle.contact_mass_kg = 0)
    name: /railsim/wheel_{wheel}/joint_states
    type: sensor_msgs/msg/JointState
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  wheelset_imu:
    # axle-box accelerometer: linear_acceleration.z = vertical acceleration of the wheelset mass
    # (m_bg2), m/s^2 up, gravity NOT included (a body at rest reads 0).
    # orientation_covariance[0] = -1 and angular_velocity_covariance[0] = -1 (not provided).
    name: /railsim/wheel_{wheel}/wheelset/imu
    type: sensor_msgs/msg/Imu
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  sleeper_imu:
    # observed sleeper (world number {sleeper}, at x = sleeper * track.sleeper_spacing_m):
    # linear_acceleration.z = vertical acceleration, m/s^2 up, gravity not included;
    # orientation_covariance[0] = -1, angular_velocity_covariance[0] = -1
    name: /railsim/sleeper_{sleeper}/imu
    type: sensor_msgs/msg/Imu
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  soil_imu:
    # soil mass {layer} (1 = top) under the observed sleeper; fields as sleeper_imu
    name: /railsim/sleeper_{sleeper}/soil_{layer}/imu
    type: sensor_msgs/msg/Imu
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  sleeper_states:
    # observed sleeper and its soil column: name[] = [sleeper, soil_1, soil_2, soil_3],
    # position[] = vertical displacement from the unloaded position, m, up positive
    # (velocity[], effort[] empty)
    name: /railsim/sleeper_{sleeper}/joint_states
    type: sensor_msgs/msg/JointState
    source: samples
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
  rail_profile:
    # the whole deformed rail of the moving track window: header.frame_id = world,
    # height 1, width = rail nodes, fields x, y, z FLOAT64 (point_step 24, little endian,
    # is_dense true). Point i: x = world x of rail node i (window origin + i * node spacing),
    # y = 0, z = rail vertical displacement, m, up positive. The window moves with the vehicle one
    # sleeper bay at a time, so x changes between messages.
    name: /railsim/track/rail_profile
    type: sensor_msgs/msg/PointCloud2
    source: fields
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
  sleeper_profile:
    # every sleeper of the window and its soil column: height 4 (row 0 = sleepers, rows 1-3 =
    # soil layers 1-3, top first), width = sleepers in the window, fields x, y, z FLOAT64.
    # Point (row r, column j): x = world x of sleeper j (world number = round(x / sleeper
    # spacing)), y = 0, z = vertical displacement of that body, m, up positive.
    name: /railsim/track/sleeper_profile
    type: sensor_msgs/msg/PointCloud2
    source: fields
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 100}
  markers:
    # RViz / Foxglove scene, namespaces: rail (LINE_STRIP), sleepers (CUBE_LIST), soil
    # (SPHERE_LIST), wheel (CYLINDER, id = wheel), wheel_mark (LINE_LIST: the flat centre
    # radius, id = wheel). Vertical displacements scaled by markers.vertical_exaggeration;
    # action ADD with frame_locked false; each message replaces the previous (same ids).
    name: /railsim/markers
    type: visualization_msgs/msg/MarkerArray
    source: fields
    decimation: 100      # 2 kHz fields / 100 = 20 Hz of sim time
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  scenario:
    # std_msgs/String data = the full scenario as YAML (railsim_node.sim.scenario_to_yaml), so a
    # run can be rebuilt from its recording; latched (transient_local). Stamp: the sim time the
    # scenario starts at (0 after construction and reset).
    name: /railsim/scenario
    type: std_msgs/msg/String
    source: once
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: transient_local, history: keep_last, depth: 1}
  diagnostics:
    # diagnostic_msgs/DiagnosticArray, one DiagnosticStatus "railsim_node: simulation" per chunk
    # (stamp = sim time at the end of the chunk), values: sim_time_s, real_time_factor_target,
    # real_time_factor_achieved, chunk_sim_s, step_cost_us (wall per step), lag_s (sim time behind
    # the real-time target), newton_iterations_max, contact (in_contact / lost), state
    # (running / paused / done). level WARN while behind the target, ERROR after a solver failure.
    name: /diagnostics
    type: diagnostic_msgs/msg/DiagnosticArray
    source: node
    decimation: 1
    enabled: true
    qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  clock:
    # rosgraph_msgs/Clock: sim time, once per chunk (and after reset)
    name: /clock
    type: rosgraph_msgs/msg/Clock
    source: node
    decimation: 1
    enabled: true
    qos: {reliability: best_effort, durability: volatile, history: keep_last, depth: 1}
