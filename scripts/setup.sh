#!/usr/bin/env bash
# Installs everything visynth needs on a fresh Debian machine: the few system libraries (Mesa EGL for
# offscreen MuJoCo, OSMesa as the alternative, X libraries bpy links against), then a Python 3.11 virtual
# environment in .venv with the project and its test tools. Safe to run again: it skips what is there, and a
# re-run on an unchanged machine is a few file checks (the stamp below); `rm .venv/.setup-stamp` forces the rest.
set -euo pipefail
cd "$(dirname "$0")/.."

DEBS=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libxrender1 libxi6 libsm6 libxkbcommon0 libxxf86vm1 libxfixes3)
PY=${PYTHON:-python3.11}
STAMP=.venv/.setup-stamp

# What a finished set-up depended on: this script, the project's requirements, the interpreter, the Debian package
# database and the names (with versions) of every distribution the venv sees, its own and those of any folder a
# .pth file adds. The same key as the last finished run's means pip and the import check would do nothing new.
setup_key() {
  shopt -s nullglob
  {
    sha256sum scripts/setup.sh pyproject.toml setup.py
    echo "$PY $(readlink -f .venv/bin/python 2>/dev/null || true)"
    printf '%s\n' "${DEBS[@]}"
    stat -c %Y /var/lib/dpkg/status 2>/dev/null || true
    local sp pth dir
    for sp in .venv/lib/python*/site-packages; do
      for pth in "$sp"/*.pth; do
        while read -r dir || [ -n "$dir" ]; do
          if [ -d "$dir" ]; then echo "$dir" && (cd "$dir" && printf '%s\n' *.dist-info *.egg-info *.pth); fi
        done <"$pth"
      done
      (cd "$sp" && printf '%s\n' *.dist-info *.egg-info *.pth)
    done
  } | sha256sum | cut -d' ' -f1
}
if [ -x .venv/bin/python ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(setup_key)" ]; then
  echo "visynth environment ready (unchanged since $(date -r "$STAMP" -u +%FT%TZ); rm $STAMP to set up again)"
  exit 0
fi
missing=()
for p in "${DEBS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
pip_install() {
  # Quiet on success; on failure show pip's output (without the machines' harmless index-location warnings).
  local log
  log=$(mktemp)
  if ! .venv/bin/python -m pip install -q "$@" >"$log" 2>&1; then
    grep -v "^WARNING: Location" "$log" >&2
    rm -f "$log"
    echo "setup: pip install $* failed" >&2
    exit 1
  fi
  rm -f "$log"
}
pip_install --upgrade pip
# torch/torchvision ranges match the wheels kept on these machines, so pip takes them from local disk.
pip_install -e ".[test,blender,ray,bench]"
.venv/bin/python - <<'PY'
import mujoco, torch, timm, cv2, deflate, numpy, scipy, gtsam, rosbags, OpenEXR, h5py, lightning
assert numpy.__version__.startswith("1.26"), numpy.__version__
print(f"visynth environment ready: numpy {numpy.__version__}, torch {torch.__version__}, mujoco {mujoco.__version__}")
PY
setup_key >"$STAMP"
