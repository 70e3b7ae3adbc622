# Wayside instruments of `railsim simulate --instruments FILE` (railsim_node.instruments).
# docs/validation.md ("Wayside instruments and trains") and railsim_node/instruments/instrument_set.py
# explain what each kind measures, its signs, filters and the detector.
# SI units. Positions are on the world track: sleeper k lies at x = k * track.sleeper_spacing_m
# (sleeper 0 at x = 0); crib k lies between sleepers k and k + 1.
# Use: railsim simulate --instruments msgs_config/instruments.yaml [--mcap run.mcap]
# Override any value per run with `--instrument-set KEY=VALUE`, e.g.
#   --instrument-set defaults.rate_hz=25000   --instrument-set instruments.crib_4.noise_std=1e-6
#   --instrument-set 'detector.alarm_levels_n=[300000, 350000]'
# (an entry of `instruments` is addressed by its name or its list index).
section:
  # R65 rail, shear strain at the neutral axis gamma = V Q / (I t G); I and G = E / (2 (1 + nu))
  # come from the scenario's rail. Q and t are estimates for the R65 profile (they scale the strain;
  # the calibrated load is exact whatever they are, since the calibration uses the same section).
  first_moment_m3: 2.70e-4       # Q, first moment of the area above the neutral axis
  web_thickness_m: 0.018         # t, web thickness at the neutral axis
  calibration_n_per_strain: null # null: I t G / Q (from the section); a number overrides it
defaults:                        # applied to every instrument unless it sets its own
  rate_hz: 50000.0               # output sample rate; must divide the probe rate 1 / (dt * probe_every)
  filter: {order: 8, cutoff_ratio: 0.4}   # Butterworth low-pass at cutoff_ratio * rate_hz; null = none
  noise_std: 0.0                 # white noise after decimation, in the instrument's own unit (strain for bridges)
  seed: 0                        # noise seed (each instrument draws from its own stream of this seed)
probe_every: 1                   # core steps per probe sample (1: the filters see every step)
detector:
  alarm_levels_n: [350000.0, 400000.0]    # wheel load alarm levels
  edge_margin_m: 0.06            # a wheel counts as inside a crib only this far from both gauges
topics:
  prefix: /railsim/instruments   # {prefix}/{name}/load|strain|imu|force, {prefix}/config, {prefix}/detector
  qos: {reliability: reliable, durability: volatile, history: keep_last, depth: 1000}
instruments:
  # A WILD site: five instrumented cribs in a row (2.7 m, most of a wheel's circumference), the
  # paper's first flat impact (x = 2.31 m at 100 km/h) falls in crib 4.
  - {name: crib_1, kind: shear_bridge, crib: 1, gauge_offset_m: 0.05}
  - {name: crib_2, kind: shear_bridge, crib: 2, gauge_offset_m: 0.05}
  - {name: crib_3, kind: shear_bridge, crib: 3, gauge_offset_m: 0.05}
  - {name: crib_4, kind: shear_bridge, crib: 4, gauge_offset_m: 0.05}
  - {name: crib_5, kind: shear_bridge, crib: 5, gauge_offset_m: 0.05}
  - {name: rail_foot_4, kind: rail_accelerometer, x_m: 2.44575}   # mid-crib 4
  - {name: sleeper_4_acc, kind: sleeper_accelerometer, sleeper: 4}
  - {name: pad_4, kind: load_cell, sleeper: 4}
  - {name: pad_5, kind: load_cell, sleeper: 5}
