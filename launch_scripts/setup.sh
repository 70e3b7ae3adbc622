#!/usr/bin/env bash
# Create .venv (Python 3.11) and install railsim into it, editable, with the test tools.
# Idempotent: a second run only checks. Usage: bash launch_scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.railsim-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[test]"
  touch "$stamp"
fi
# Software Vulkan for headless rerun pictures (`railsim snapshot`): Debian's mesa-vulkan-drivers
# (llvmpipe). Installed only when running as root with apt-get and the package is missing;
# skipped quietly otherwise (set RAILSIM_NO_APT=1 to skip). Without it `railsim snapshot` fails
# with "No graphics adapter was found" unless the machine has a GPU driver.
if [ "${RAILSIM_NO_APT:-0}" != 1 ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 \
   && ! dpkg-query -W -f='${Status}' mesa-vulkan-drivers 2>/dev/null | grep -q "install ok installed"; then
  export DEBIAN_FRONTEND=noninteractive
  { apt-get install -y -q mesa-vulkan-drivers >/dev/null 2>&1 \
    || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q mesa-vulkan-drivers >/dev/null 2>&1; }; } \
    || echo "setup.sh: could not install mesa-vulkan-drivers; railsim snapshot needs a Vulkan driver" >&2
fi
