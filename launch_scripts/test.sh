#!/usr/bin/env bash
# Set up, then run the test suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash launch_scripts/setup.sh
exec .venv/bin/python -m pytest -q "$@"
