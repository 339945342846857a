#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, then the lint (ruff), the import contract
# (scripts/contract.py), the installed-wheel check (scripts/wheel_check.sh) and the whole suite on the CPU.
#   bash scripts/test.sh          everything (what CI runs)
#   bash scripts/test.sh --fast   the fast loop: ruff, the contract and the tests not marked slow (no wheel check)
# Other arguments go to pytest (and skip ruff and the wheel check; the contract always runs first).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
# pytest keeps its assertion-rewritten test modules in tests/__pycache__ (git ignores it) only where bytecode may be
# written; without that cache every worker rewrites every test module again, about 3 s of CPU each run.
unset PYTHONDONTWRITEBYTECODE
# Whole test files per worker (--dist loadfile): with xdist's default, a file's tests can land on both workers and
# its module-scoped fixtures (a rendered sequence, a trained network) are then built twice.
dist=(-n 2 --dist loadfile)
fast=0
if [ "${1:-}" = "--fast" ]; then
  fast=1
  shift
fi
if [ $# -eq 0 ]; then
  echo "ruff: $(.venv/bin/ruff --version)"
  .venv/bin/ruff check .
fi
.venv/bin/python scripts/contract.py
if [ $fast -eq 1 ]; then
  exec .venv/bin/python -m pytest "${dist[@]}" -q -m "not slow" "$@"
fi
[ $# -eq 0 ] && bash scripts/wheel_check.sh .venv/bin/python
# The suite's temporary files peak at about 1.2 GB (measured with pytest -n 2); say so before a full disk
# turns into dozens of errors at tmp_path's set-up.
free_mb=$(df -Pm "${TMPDIR:-/tmp}" | awk 'NR == 2 {print $4}')
[ "$free_mb" -ge 2000 ] || echo "scripts/test.sh: warning: only $free_mb MB free in ${TMPDIR:-/tmp}; the tests need about 1200 MB" >&2
exec .venv/bin/python -m pytest "${dist[@]}" -q "$@"
