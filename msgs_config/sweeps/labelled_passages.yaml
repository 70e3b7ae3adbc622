# A labelled data set of train passages, flats and loads drawn per case from seeded distributions:
#   railsim simulate --sweep msgs_config/sweeps/labelled_passages.yaml [--workers N | --scheduler tcp://HOST:PORT]
# Format: railsim_node/commands/sweep_spec.py. Each case is one whole passage past the default
# site: recordings/<id>.mcap (the site's signals, the detector, the truth), <id>.truth.csv beside
# it (per wheel: wagon, load, every flat's length, depth, shape and angle, passing times) and its
# wheels' rows in wheels.parquet (detector figures and the truth's first flat, joined on `id` to
# the case's keys in summary.parquet). Started again it runs only the cases without a row.
name: labelled_passages
scenario: null                   # the paper's track and wagon
set:
  - train.layout=train
  - train.wagons=10
  - solver.dt_s=1e-5
  - wheel.flats=[]               # unused with a draw: every wheel's flats are drawn
  # the flat population each case draws from (the grid and the cases change parts of it)
  - 'train.wheel_flats={share_flat: 0.05, share_rounded: 0.3,
       length_m: {distribution: lognormal, median: 0.05, sigma: 0.5, low: 0.02, high: 0.15}}'
  - 'train.loads={payload_kg: {distribution: uniform, low: 0, high: 60000}}'
instruments: default             # msgs_config/instruments.yaml, the wayside site
instrument_set: []
record: true
grid:                            # 5 seeds x 3 speeds x 2 flat populations x 2 tracks = 60 passages
  train.wheel_flats.seed: [1, 2, 3, 4, 5]                  # more seeds, more passages
  vehicle.speed_kmh: [60, 100, 140]
  train.wheel_flats.length_m.median: [0.03, 0.06]          # short new flats, longer ones
cases:                           # the same draws on two track conditions
  - {name: new_pads, train.loads.seed: 1}
  - {name: soft_pads, train.loads.seed: 2, track.pad.stiffness_n_m: 7e7}
