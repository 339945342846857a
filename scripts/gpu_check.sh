#!/usr/bin/env bash
# The checks that need a CUDA GPU, in one run: tests/test_gpu.py (tensor paths on the device equal the numpy
# ones, SML on the GPU vs the CPU, a 16-mixed training run), then bench/align.py and bench/sml.py with their
# CUDA columns and `visynth bench pipeline --device cuda`. About 5 minutes on one H100.
#
# It uses $PYTHON (default: the machine's own python3) as it is (torch, lightning, numba, scipy, timm, h5py,
# OpenCV): only training/, eval/ and bench/ are imported, so the simulator's dependencies need not be there.
# Logs go to $OUT (a device machine's output folder) or out/gpu_check; the exit status is the tests'.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-out/gpu_check}"
mkdir -p "$out"
# visynth.* from this checkout without installing it: a link tree (what setuptools' strict editable mode builds),
# visynth/ holding the command's files and each top-level folder under its namespace name (setup.py).
links=$(mktemp -d)
trap 'rm -rf "$links"' EXIT
mkdir "$links/visynth"
ln -s "$PWD"/visynth/*.py "$links/visynth/"
for d in base scenes sim imu_synth vio training eval; do ln -s "$PWD/$d" "$links/visynth/$d"; done
export PYTHONPATH="$links" PYTHONUNBUFFERED=1
py="${PYTHON:-python3}"
"$py" - <<'PY' || exit 2
import sys
try:
    import torch
except ImportError:
    sys.exit("gpu_check: this python has no torch; set PYTHON to one that has")
if not torch.cuda.is_available():
    sys.exit("gpu_check: torch sees no CUDA device")
print(torch.cuda.get_device_name(0), "torch", torch.__version__)
PY
"$py" -m pytest -q -p no:cacheprovider tests/test_gpu.py 2>&1 | tee "$out/test_gpu.log"
status=${PIPESTATUS[0]}
"$py" bench/align.py --frames 4 --repeats 3 2>&1 | tee "$out/bench_align.log"
"$py" bench/sml.py 2>&1 | tee "$out/bench_sml.log"
"$py" -m visynth bench pipeline --device cuda --runs 30 --warmup 10 2>&1 | tee "$out/bench_pipeline.log"
exit "$status"
