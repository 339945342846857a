#!/usr/bin/env bash
# The main job: set up, then run the whole sim-to-real loop in one command (`visynth demo`): a MuJoCo training set
# and held-out test sets (training condition, sparsity shift, Blender/Cycles renderer shift), the IMU check and
# Allan fit, SML training, GA vs GA+SML on every test set, and out/demo/report.md + report.html.
#   bash scripts/demo.sh                 # full: under 20 minutes on 2 CPU cores
#   bash scripts/demo.sh --quick         # under 5 minutes
#   bash scripts/demo.sh --out DIR --mono midas_small:midas_v21_small_256.pt --seed 1 --workers 2
# Killed part-way? Run the same command again: finished stages are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
.venv/bin/visynth demo "$@"
