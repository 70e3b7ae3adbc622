#!/usr/bin/env bash
# railsim-node with a live rerun viewer (needs a display) and the MCAP recording.
#   bash launch_scripts/node_live_rerun.sh                    # spawns the rerun viewer
#   RERUN_MODE=connect bash launch_scripts/node_live_rerun.sh # stream to a running viewer
#   RERUN_MODE=serve   bash launch_scripts/node_live_rerun.sh # host gRPC; then `rerun <uri from the log>`
# Relies on the node's `rerun` parameter handing the mode to railsim_node.viz.rerun_sink.RerunSink
# .for_mode (issue 6; modes off|save|spawn|connect|serve, combinable as 'spawn,save') and on the
# `rerun` viewer binary that rerun-sdk installs into .venv/bin. real_time_factor 1 is slower
# than the core at dt 1e-6: the node runs at its best rate and says so once.
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch_scripts/setup.sh
mkdir -p recordings
export PATH="$PWD/.venv/bin:$PATH"   # so rerun's spawn finds the viewer
exec .venv/bin/railsim-node --ros-args --params-file msgs_config/node_params.yaml \
  -p rerun:="${RERUN_MODE:-spawn}" "$@"
