#!/usr/bin/env bash
# Set up, then simulate the built-in default scenario (the paper's case) and write its summary.
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch_scripts/setup.sh
mkdir -p recordings
exec .venv/bin/railsim simulate --summary recordings/summary.json "$@"
