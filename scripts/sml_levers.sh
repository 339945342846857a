#!/usr/bin/env bash
# What caps the SML's gain under XIVO-like points (issue 28 §2): one SML (seed 0) per lever on a finished full
# demo's data, each scored like the demo (visynth eval, GA only and GA+SML on the same pixels, 640 x 480).
#   bash scripts/sml_levers.sh DEMO_DIR OUT_DIR      (DEMO_DIR: a `visynth demo` run; its data is only read,
#                                                     except one new sparse set, xivo_150_vio_alive170)
# Levers (each against the demo's own seed-0 training, in DEMO_DIR/eval/*/seed0):
#   xivo_only    trained on XIVO-VIO points alone (in-domain), not the mix
#   steps_1200   4x the demo's 300 training steps
#   no_push      the stand-in without its per-object pushes (object_push=0), trained and scored so
#   alive170     XIVO-like points whose tracker keeps 170 tracks alive (not 3 x 150) and reports every mature
#                one, with XIVO's 15 px mask (min_distance_px 7), trained in the mix and scored
set -euo pipefail
demo=$(realpath "$1"); out=$2
py=${PYTHON:-.venv/bin/python}
export OMP_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
data=$demo/data/data
mkdir -p "$out"
stand_in="scale_field=0.15,object_push=0.15"

train_and_score() {  # NAME STEPS SPARSE(comma list) STAND_IN TESTS(comma list)
  local name=$1 steps=$2 sparse=$3 errors=$4 tests=$5 d=$out/$1
  [ -f "$d/done" ] && return 0
  rm -rf "$d"; mkdir -p "$d"
  "$py" - "$demo/configs/train.yaml" "$d" "$steps" "$sparse" "$errors" "$out/cache" <<'PY'
import sys, yaml
base, d, steps, sparse, errors, cache = sys.argv[1:]
c = yaml.safe_load(open(base))
c["trainer"]["out_dir"], c["trainer"]["max_steps"] = d + "/train", int(steps)
c["data"]["train"]["sparse"] = sparse.split(",")
c["data"]["mono"]["options"].update({k: float(v) for k, v in (kv.split("=") for kv in errors.split(","))})
c["data"]["cache_dir"], c["seed"] = cache, 0
yaml.safe_dump(c, open(d + "/train.yaml", "w"))
PY
  "$py" -m visynth train --config "$d/train.yaml" --threads 1 --quiet > "$d/train.log" 2>&1
  local ckpt; ckpt=$(ls "$d"/train/checkpoints/*.ckpt | tail -1)
  for sp in ${tests//,/ }; do
    "$py" -m visynth eval --checkpoint "$ckpt" --dataset "visynth:$data" --split test --sparse "$sp" \
      --mono "simulated:0:$errors" --seed 0 --figures 0 --device cpu --threads 1 --quiet --out "$d/eval_$sp" \
      > "$d/eval_$sp.log" 2>&1
  done
  touch "$d/done"
}

all=vins_150_gt,xivo_150_vio,vins_150_vio
train_and_score xivo_only 300 xivo_150_vio "$stand_in" "$all"
train_and_score steps_1200 1200 "$all" "$stand_in" "$all"
train_and_score no_push 300 "$all" "scale_field=0.15,object_push=0" "$all"
params=$out/alive170.yaml
echo "pattern_params: {max_tracks: 170, min_distance_px: 7.0}" > "$params"
for seq in "$data"/*/*/*/; do
  [ -f "$seq/sparse/xivo_150_vio_alive170/stats.json" ] || "$py" -m visynth sparsify "$seq" --pattern xivo \
    --points 150 --source vio --name xivo_150_vio_alive170 --params "$params" --quiet > /dev/null
done
train_and_score alive170 300 vins_150_gt,xivo_150_vio_alive170,vins_150_vio "$stand_in" "$all,xivo_150_vio_alive170"
"$py" scripts/sml_levers_table.py "$demo" "$out"
