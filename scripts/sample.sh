#!/usr/bin/env bash
# The main job of the README: set up, then generate a sample sequence with every sensor into out/sample:
# RGB-D + instance ids (MuJoCo), a D435i-like IMU at 400 Hz, VINS-style and XIVO-style sparse depth, a
# report of the sparse points, a scene map, the EuRoC and VOID exports, and a contact sheet of it all.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
OUT=${1:-out/sample}
V=.venv/bin/visynth
$V generate --preset indoor --trajectory handheld --frames 60 --fps 10 --width 640 --height 480 --seed 0 \
  --imu d435i --sparse vins:150:gt --sparse xivo:150:triangulated --out "$OUT"
$V sparsify "$OUT" --pattern vins --points 150 --name vins_150_gt --report --quiet
$V imu check "$OUT"
$V scene --preset indoor --seed 0 --out "$OUT.scene.png"
$V export "$OUT" --format euroc --out "$OUT.euroc"
$V export "$OUT" --format void --sparse vins_150_gt --out "$OUT.void"
.venv/bin/python scripts/sample_sheet.py "$OUT" "$OUT.sheet.png"
echo "sample sequence in $OUT (scene map $OUT.scene.png, contact sheet $OUT.sheet.png, exports $OUT.euroc and $OUT.void)"
