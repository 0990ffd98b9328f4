#!/usr/bin/env bash
# The prepared GPU run (README "Training on a GPU"): on a fresh GPU machine with this checkout,
# within a wall-clock budget (default 540 s), it
#   1. installs what is missing (a venv .venv-gpu with the tgmp module and the warp extra; set
#      TGMP_WHEELHOUSE to a folder of wheels on a machine without a package index),
#   2. prints the MuJoCo Warp backend's control steps/s beside mujoco.rollout at 1,024 / 4,096 /
#      8,192 worlds on flat and on the training grid (benchmarks/bench_warp.py),
#   3. measures the training loop's samples/s at the same sizes (3 iterations each),
#   4. trains the walking campaign's line (recipe walk_flat_t11 with the velocity estimator, as
#      T19) on the warp backend for the rest of the time, starting from the committed milestone
#      models/walk_flat_t19 (the policy on its own, on the deployed gains), with a checkpoint every
#      5 iterations, then plots its curves.
# Everything goes to OUT (the first argument, else $OUT, else gpu_out): gpu_run.log,
# bench_warp.json, train_speed.json, run/ (TensorBoard, checkpoints, manifest.json), curves.png.
#
#   tools/gpu_run.sh [OUT]
#
# Settings (environment): TGMP_GPU_SECONDS (540), TGMP_GPU_DEVICE (cuda; "cpu" runs the whole
# script on warp's CPU device as a check), TGMP_GPU_SIZES ("1024 4096 8192"), TGMP_GPU_ENVS (4096
# robots for the training run).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-${OUT:-gpu_out}}"
budget="${TGMP_GPU_SECONDS:-540}"
device="${TGMP_GPU_DEVICE:-cuda}"
read -r -a sizes <<<"${TGMP_GPU_SIZES:-1024 4096 8192}"
envs="${TGMP_GPU_ENVS:-4096}"
torch_device=cpu
[[ "$device" == cuda* ]] && torch_device=cuda
start=$(date +%s)
left() { echo $((budget - ($(date +%s) - start))); }
mkdir -p "$out"
exec > >(tee -a "$out/gpu_run.log") 2>&1

echo "== machine"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>/dev/null || echo "no nvidia-smi"
nproc
py=python3
if ! "$py" -c "import tgmp, tgmp_train, mujoco_warp, torch" 2>/dev/null; then
  echo "== install (.venv-gpu)"
  [[ -x .venv-gpu/bin/python ]] || "$py" -m venv .venv-gpu
  py=.venv-gpu/bin/python
  pip_args=(--quiet)
  [[ -n "${TGMP_WHEELHOUSE:-}" ]] && pip_args+=(--no-index --find-links "$TGMP_WHEELHOUSE")
  "$py" -m pip install "${pip_args[@]}" ./crates/tgmp-py "./python/train[warp]"
fi
"$py" -c "import torch, warp; print('torch', torch.__version__, 'cuda', torch.cuda.is_available()); warp.init()"
cli=("$py" -c "from tgmp_train.cli import main; main()")

echo "== benchmark ($(left) s left)"
timeout "$(($(left) / 3))" "$py" benchmarks/bench_warp.py --device "$device" --sizes "${sizes[@]}" \
  --out "$out/bench_warp.json" || echo "benchmark stopped (time or error): see above"

echo "== training loop samples/s ($(left) s left)"
speeds="{}"
for n in "${sizes[@]}"; do
  (($(left) > 120)) || break
  dir="$out/train_speed/$n"
  timeout "$(($(left) / 4))" "${cli[@]}" train-policy --recipe walk_flat_t11 --policy.velocity-estimator 256 128 \
    --env.num-envs "$n" --env.sim.backend warp \
    --env.sim.warp-device "$device" --runner.device "$torch_device" --runner.max-iterations 3 \
    --runner.no-tensorboard --runner.log-dir "$dir" || echo "N = $n stopped (time or error)"
  if [[ -f "$dir/manifest.json" ]]; then
    speeds=$("$py" -c "import json,sys; d=json.loads(sys.argv[1]); m=json.load(open(sys.argv[2]))['metrics']; \
d[sys.argv[3]]={k: m[k] for k in ('perf/steps_per_second','perf/collection_time','perf/learn_time')}; print(json.dumps(d))" \
      "$speeds" "$dir/manifest.json" "$n")
  fi
done
echo "$speeds" | tee "$out/train_speed.json"

echo "== training run ($(left) s left)"
seconds=$(($(left) - 45))
if ((seconds > 60)); then
  # The milestone's environment state is for 512 robots: start the networks from it (init-from)
  # with the recipe's assistant level (0: off), rather than resuming its environment.
  timeout --signal INT "$seconds" "${cli[@]}" train-policy --recipe walk_flat_t11 --policy.velocity-estimator 256 128 \
    --env.num-envs "$envs" --env.sim.backend warp --env.sim.warp-device "$device" --runner.device "$torch_device" \
    --runner.init-from models/walk_flat_t19 --runner.save-interval 5 \
    --runner.log-dir "$out/run" || echo "training stopped at the time limit (checkpoints every 5 iterations)"
  "${cli[@]}" curves --run-dirs "$out/run" --output "$out/curves.png" \
    --tags episode/length reward/lin_vel_tracking reward/ang_vel_tracking loss/estimation perf/steps_per_second \
    || echo "no curves (no events written)"
else
  echo "no time left to train"
fi
echo "== done in $(($(date +%s) - start)) s; outputs in $out"
