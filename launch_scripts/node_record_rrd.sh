#!/usr/bin/env bash
# railsim-node + MCAP recording + rerun .rrd file, headless (no window): the default for servers.
#   bash launch_scripts/node_record_rrd.sh [ROS args, e.g. -p real_time_factor:=0.0]
# Writes recordings/<scenario>-<UTC>.mcap (record_path, railsim_node.recording.writer.Recorder,
# issue 4) and recordings/<scenario>-<UTC>.rrd (rerun:=save, railsim_node.viz.rerun_sink.RerunSink
# .for_mode, issue 6). Open them later with `rerun FILE.rrd` / `railsim view FILE.mcap`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch_scripts/setup.sh
mkdir -p recordings
exec .venv/bin/railsim-node --ros-args --params-file msgs_config/node_params.yaml \
  -p record_path:="recordings/{scenario}-{utc}.mcap" -p rerun:=save "$@"
