# A scenario sweep: railsim simulate --sweep msgs_config/sweeps/example.yaml [--out DIR]
#   [--workers N | --scheduler tcp://HOST:PORT]. Format: railsim_node/commands/sweep_spec.py.
# One MCAP recording and one row of summary.csv per case, in sweeps/<name>/ (or --out);
# started again after an interruption it runs only the cases without a row.
name: example_flats_speeds
scenario: null                   # the paper's case
set:                             # every case: dt 1e-5 s (fast), long enough for the wheel to pass the site
  - solver.dt_s=1e-5
  - solver.duration_s=0.12
instruments: default             # msgs_config/instruments.yaml (null: no instruments)
instrument_set: []
record: true
grid:                            # 3 speeds x 3 flats x 2 loads = 18 cases
  vehicle.speed_kmh: [60, 100, 140]
  wheel.flats:
    - []
    - [{length_m: 0.05, angle_deg: 0.0, shape: sharp, depth_m: 0.0}]
    - [{length_m: 0.1, angle_deg: 0.0, shape: sharp, depth_m: 0.0}]
  vehicle.car_body_mass_kg: [8743.0, 12000.0]
