#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, then the lint (ruff), the installed-wheel check
# (scripts/wheel_check.sh) and the whole suite on the CPU. Arguments go to pytest (and skip the first two).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
if [ $# -eq 0 ]; then
  echo "ruff: $(.venv/bin/ruff --version)"
  .venv/bin/ruff check .
  bash scripts/wheel_check.sh .venv/bin/python
fi
exec .venv/bin/python -m pytest -n 2 -q "$@"
