#!/usr/bin/env bash
# Builds visynth's wheel, installs it into a clean virtual environment (no system site-packages, no source
# tree on the path) and runs the installed command: `visynth dataset build --preset void-like --help`, the
# preset itself (package data), and one tiny generate. Proves a non-editable install ships what it needs.
# Dependencies come from pip's usual sources (on these machines the local wheelhouse and index in pip.conf).
# Usage: scripts/wheel_check.sh [PYTHON]   (default: .venv/bin/python, the interpreter that builds the wheel)
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
PY=${1:-.venv/bin/python}
[ -x "$PY" ] || PY=python3.11
WORK=$(mktemp -d "${TMPDIR:-/tmp}/visynth-wheel.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

step() { echo "wheel_check: $*"; }
step "building the wheel"
# From a copy of the files git knows (tracked, or new and not ignored): setuptools builds in the source
# folder, and a stale build/ there could slip files into the wheel that the tree no longer has.
mkdir "$WORK/src"
git -C "$REPO" ls-files -z --cached --others --exclude-standard | tar -C "$REPO" --null -T - -cf - | tar -C "$WORK/src" -xf -
"$PY" -m pip wheel -q --no-deps --no-build-isolation -w "$WORK/dist" "$WORK/src" >"$WORK/build.log" 2>&1 \
  || { cat "$WORK/build.log" >&2; echo "wheel_check: building the wheel failed" >&2; exit 1; }
WHEEL=$(ls "$WORK"/dist/visynth-*.whl)
"$PY" -m zipfile -l "$WHEEL" >"$WORK/wheel.txt"
for f in sim/dataset/presets/void-like.yaml imu_synth/presets/euroc.yaml visynth/cli.py base/io.py; do
  grep -q "^$f " "$WORK/wheel.txt" || { echo "wheel_check: $WHEEL lacks $f" >&2; exit 1; }
done

step "installing $(basename "$WHEEL") into a clean venv"
"$PY" -m venv "$WORK/venv"  # --system-site-packages is off by default
"$WORK/venv/bin/python" -m pip install -q "$WHEEL" >"$WORK/install.log" 2>&1 \
  || { grep -v "^WARNING: Location" "$WORK/install.log" >&2; echo "wheel_check: pip install failed" >&2; exit 1; }

# Run from an empty folder with a clean PYTHONPATH, so only the installed copy can be imported.
cd "$WORK"
export PYTHONPATH= MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
V="$WORK/venv/bin"
step "visynth dataset build --preset void-like --help"
"$V/visynth" dataset build --preset void-like --help >/dev/null
"$V/python" - <<'PY'
import sim
from pathlib import Path
from sim.dataset.config import load_config, preset_names, preset_path
assert "site-packages" in sim.__file__, f"imported the source tree, not the wheel: {sim.__file__}"
assert preset_names() == ["tartanair-style", "void-like"], preset_names()
config = load_config(preset_path("void-like"))
print(f"wheel_check: presets from the wheel: {preset_names()} (void-like: {len(config.families)} families)")
PY
step "one tiny generate"
"$V/visynth" generate --frames 2 --width 32 --height 24 --quality fast --imu euroc --quiet --out "$WORK/seq"
"$V/python" -c "
from sim.sequence import load_sequence
s = load_sequence('$WORK/seq')
assert len(s) == 2 and s[1].depth.shape == (24, 32) and 'imu' in s.meta
print('wheel_check: generated', s.root, 'from the installed wheel')"
step "ok"
