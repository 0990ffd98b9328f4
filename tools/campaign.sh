#!/usr/bin/env bash
# Start or continue a long training run in the background, outside the checkout.
#
#   tools/campaign.sh NAME RECIPE [tgmp-train flags...]
#
# The run lives in $TGMP_RUNS/NAME (default ~/.cache/tgmp/runs/NAME): TensorBoard events,
# checkpoints model_<iteration>.pt (every --runner.save-interval iterations) and manifest.json.
# If that folder already holds a checkpoint the run resumes from the newest one (networks,
# optimisers, normalisers, curriculum, random streams, step and time counters); otherwise it
# starts. The process runs under nohup, its output appended to NAME/train.log, its pid in NAME/pid.
set -euo pipefail
if (( $# < 2 )); then
  echo "usage: $0 NAME RECIPE [tgmp-train flags...]" >&2
  exit 2
fi
name=$1 recipe=$2
shift 2
root="${TGMP_RUNS:-$HOME/.cache/tgmp/runs}"
run="$root/$name"
mkdir -p "$run"
if [[ -f "$run/pid" ]] && kill -0 "$(cat "$run/pid")" 2>/dev/null; then
  echo "run $name is already running (pid $(cat "$run/pid"))" >&2
  exit 1
fi
train="${TGMP_TRAIN:-tgmp-train}"
args=(train-policy --recipe "$recipe" --runner.log-dir "$run")
if compgen -G "$run/model_*.pt" >/dev/null; then
  args+=(--runner.resume "$run")
  echo "resuming $name from $run"
else
  echo "starting $name in $run"
fi
nohup $train "${args[@]}" "$@" >>"$run/train.log" 2>&1 &
echo $! >"$run/pid"
echo "pid $(cat "$run/pid"); log $run/train.log"
