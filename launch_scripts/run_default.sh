#!/usr/bin/env bash
# The main job: set up, then run railsim-node on the built-in default scenario (the paper's case,
# msgs_config/node_params.yaml), publishing on ROS 2, recording every topic to
# recordings/paper_2014-<UTC>.mcap and the rerun 3D view to the .rrd beside it; the node exits when the scenario's duration (0.12 s of sim
# time) is done. Extra arguments are ROS arguments, e.g. -p real_time_factor:=0.0.
# Offline, without ROS: .venv/bin/railsim simulate --summary recordings/summary.json
set -euo pipefail
cd "$(dirname "$0")/.."
exec bash launch_scripts/node.sh "$@"
