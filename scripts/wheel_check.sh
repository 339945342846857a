#!/usr/bin/env bash
# Builds visynth's wheel, installs it into a clean virtual environment (no system site-packages, no source
# tree on the path) and runs the installed command: `visynth dataset build --preset void-like --help`, the
# preset itself (package data), and one tiny generate. Proves a non-editable install ships what it needs.
# The wheel goes in with --no-deps; its dependencies are borrowed from the interpreter that built it (a .pth
# line names that environment's site-packages, whose own .pth files -- the editable install's hook among
# them -- are not processed, so the source tree stays invisible), and `pip check` proves the wheel's declared
# requirements are met. Installing torch afresh would cost CI twenty minutes and prove nothing about us.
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
for f in visynth/sim/dataset/presets/void-like.yaml visynth/imu_synth/presets/euroc.yaml visynth/cli.py visynth/base/io.py; do
  grep -q "^$f " "$WORK/wheel.txt" || { echo "wheel_check: $WHEEL lacks $f" >&2; exit 1; }
done
# One import namespace: the wheel's only top-level names are visynth and its metadata.
tops=$(awk 'NR > 1 {split($1, p, "/"); print p[1]}' "$WORK/wheel.txt" | sort -u | grep -v '\.dist-info$' | tr '\n' ' ')
[ "$tops" = "visynth " ] || { echo "wheel_check: top-level names in the wheel: $tops(expected visynth only)" >&2; exit 1; }

step "installing $(basename "$WHEEL") into a clean venv"
"$PY" -m venv --without-pip "$WORK/venv"  # no system site-packages; its own old pip/setuptools would shadow ours
"$PY" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])" \
  >"$("$WORK/venv/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/_deps.pth"
"$PY" -m pip --python "$WORK/venv/bin/python" install -q --no-deps "$WHEEL" >"$WORK/install.log" 2>&1 \
  || { grep -v "^WARNING: Location" "$WORK/install.log" >&2; echo "wheel_check: pip install failed" >&2; exit 1; }
"$PY" -m pip --python "$WORK/venv/bin/python" check >"$WORK/check.log" 2>&1 \
  || { cat "$WORK/check.log" >&2; echo "wheel_check: the wheel's requirements are not met" >&2; exit 1; }

# Run from an empty folder with a clean PYTHONPATH, so only the installed copy can be imported.
cd "$WORK"
export PYTHONPATH= MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
V="$WORK/venv/bin"
step "visynth dataset build --preset void-like --help"
"$V/visynth" dataset build --preset void-like --help >/dev/null
"$V/python" - <<'PY'
import importlib.util
import sys
import visynth.sim as sim
from visynth.sim.dataset.config import load_config, preset_names, preset_path
assert sim.__file__.startswith(sys.prefix), f"imported {sim.__file__}, not the wheel installed in {sys.prefix}"
shadowing = [n for n in ("base", "scenes", "sim", "imu_synth", "vio", "training", "eval") if importlib.util.find_spec(n)]
assert not shadowing, f"the wheel installs generic top-level packages: {shadowing}"
assert preset_names() == ["tartanair-style", "void-like"], preset_names()
config = load_config(preset_path("void-like"))
print(f"wheel_check: presets from the wheel: {preset_names()} (void-like: {len(config.families)} families)")
PY
step "one tiny generate"
"$V/visynth" generate --frames 2 --width 32 --height 24 --quality fast --imu euroc --quiet --out "$WORK/seq"
"$V/python" -c "
from visynth.sim.sequence.reader import load_sequence
s = load_sequence('$WORK/seq')
assert len(s) == 2 and s[1].depth.shape == (24, 32) and 'imu' in s.meta
print('wheel_check: generated', s.root, 'from the installed wheel')"
step "ok"
