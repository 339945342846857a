#!/usr/bin/env bash
# The SML under XIVO-like points when its monocular input is a learned network, not the stand-in (issue 28 §2:
# what caps the gain). The stand-in's errors (training.mono.simulated) are zero-mean random draws: a smooth field in
# world coordinates and one push per object, which nothing in a frame predicts where no sparse point lies. A
# network's errors are partly systematic, and an SML can learn those everywhere.
#   bash scripts/sml_learned_mono.sh DEMO_DIR OUT_DIR [MONO_STEPS]
# DEMO_DIR: a finished full `visynth demo` run; its data is only read. Steps (each skipped when its output exists):
#   1. the train-mono set of training/configs/mono_dataset.yaml (other scenes than the demo's), into OUT_DIR;
#   2. the train-mono network of training/configs/mono_cpu.yaml on it, MONO_STEPS steps (default 900, the recipe
#      of docs/results/2026-12-24-stand-in-calibration.md);
#   3. three SMLs (seeds 0-2), the demo's train config with that network as data.mono;
#   4. each scored like the demo (visynth eval, the held-out scenes, 640 x 480) on the demo's three sparse sets,
#      and GA x the scaffolding alone (scripts/scaffold_only.py) with the network and with the stand-in;
#   5. the table (scripts/sml_learned_mono_table.py).
set -euo pipefail
demo=$(realpath "$1"); out=$(mkdir -p "$2" && realpath "$2"); mono_steps=${3:-900}
py=${PYTHON:-.venv/bin/python}
export OMP_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
data=$demo/data/data
sets=(vins_150_gt xivo_150_vio vins_150_vio)

[ -f "$out/mono_small/manifest.json" ] || "$py" -m visynth dataset build --config training/configs/mono_dataset.yaml \
  --out "$out/mono_small" --workers 2
ckpt=$out/mono_net/checkpoints/last.ckpt
if [ ! -f "$ckpt" ]; then
  "$py" - "$out" "$mono_steps" <<'PY'
import sys, yaml
out, steps = sys.argv[1], int(sys.argv[2])
c = yaml.safe_load(open("training/configs/mono_cpu.yaml"))
c["data"]["sources"][0]["root"] = c["data"]["val"]["root"] = out + "/mono_small"
c["data"]["cache_dir"], c["trainer"]["out_dir"] = out + "/mono_cache", out + "/mono_net"
c["trainer"]["max_steps"] = steps
c["trainer"].pop("max_time", None)  # the steps are the budget here, not the acceptance run's 27 minutes
yaml.safe_dump(c, open(out + "/mono_net.yaml", "w"))
PY
  "$py" -m visynth train-mono --config "$out/mono_net.yaml" --threads 2 --quiet > "$out/mono_net.log" 2>&1
fi
mono="visynth:$ckpt"

train_sml() {  # SEED
  local d=$out/sml_s$1
  [ -f "$d/done" ] && return 0
  rm -rf "$d"; mkdir -p "$d"
  "$py" - "$demo/configs/train.yaml" "$d" "$1" "$ckpt" "$out/sml_cache" <<'PY'
import sys, yaml
base, d, seed, ckpt, cache = sys.argv[1:]
c = yaml.safe_load(open(base))
c["trainer"]["out_dir"], c["seed"] = d + "/train", int(seed)
c["data"]["mono"] = {"name": "visynth", "options": {"weights": ckpt}}
c["data"]["cache_dir"] = cache
yaml.safe_dump(c, open(d + "/train.yaml", "w"))
PY
  "$py" -m visynth train --config "$d/train.yaml" --threads 1 --quiet > "$d/train.log" 2>&1
  local sml; sml=$(ls "$d"/train/checkpoints/*.ckpt | tail -1)
  for sp in "${sets[@]}"; do
    "$py" -m visynth eval --checkpoint "$sml" --dataset "visynth:$data" --split test --sparse "$sp" --mono "$mono" \
      --seed 0 --figures 0 --device cpu --threads 1 --quiet --out "$d/eval_$sp" > "$d/eval_$sp.log" 2>&1
  done
  touch "$d/done"
}

train_sml 0  # alone first: it fills the shared cache
train_sml 1 & train_sml 2 & wait
sparse_args=(); for sp in "${sets[@]}"; do sparse_args+=(--sparse "$sp"); done
for name in network stand-in; do
  [ -f "$out/scaffold_only_$name.md" ] && continue
  spec=$mono; [ "$name" = stand-in ] && spec="simulated:0:scale_field=0.15,object_push=0.15"
  "$py" scripts/scaffold_only.py --dataset "visynth:$data" --split test "${sparse_args[@]}" --mono "$spec" \
    --reach 0.5 --neighbours 5 > "$out/scaffold_only_$name.md.part" && mv "$out/scaffold_only_$name.md.part" "$out/scaffold_only_$name.md"
done
"$py" scripts/sml_learned_mono_table.py "$demo" "$out"
