#!/usr/bin/env bash
# Walking evaluation of the checkpoints of campaign runs while they train.
#
#   tools/evaluate_arms.sh OUT NAME [NAME...]
#
# Watches $TGMP_RUNS/NAME (default ~/.cache/tgmp/runs/NAME) for checkpoints model_<N>.pt with N a
# multiple of EVERY (default 50) and at least FROM (default 0) that have no evaluation in OUT yet,
# once the run has written its manifest.json (which gives eval-walking the run's environment).
# For each, every named run that is training (NAME/pid, from tools/campaign.sh) is paused
# (SIGSTOP) so the evaluation gets the cores, `tgmp-train eval-walking` writes
# OUT/eval_NAME_<N>.json (64 trials per command unless TRIALS says otherwise), and the runs are
# resumed (SIGCONT, also when this script is interrupted). One line per evaluation goes to
# OUT/summary.md (tools/eval_table.py, run by PYTHON: an interpreter of the environment
# tgmp-train is installed in, default python3); a failed evaluation leaves its log and a .failed
# marker and is not retried. Runs until killed; ONCE=1 evaluates what is there and exits.
set -euo pipefail
if (( $# < 2 )); then
  echo "usage: $0 OUT NAME [NAME...]" >&2
  exit 2
fi
out=$1
shift
names=("$@")
root="${TGMP_RUNS:-$HOME/.cache/tgmp/runs}"
train="${TGMP_TRAIN:-tgmp-train}"
every="${EVERY:-50}" from="${FROM:-0}" trials="${TRIALS:-64}"
here="$(cd "$(dirname "$0")" && pwd)"
python="${PYTHON:-python3}"
mkdir -p "$out"
for name in "${names[@]}"; do
  [[ -d "$root/$name" ]] || { echo "no run folder $root/$name" >&2; exit 2; }
done

paused=()
resume() {
  if (( ${#paused[@]} )); then
    kill -CONT "${paused[@]}" 2>/dev/null || true
  fi
  paused=()
}
trap resume EXIT
trap 'exit 130' INT
trap 'exit 143' TERM  # both through the EXIT trap: the arms run again

while true; do
  todo=()
  for name in "${names[@]}"; do
    # eval-walking builds a checkpoint's environment from the run's manifest.json; a folder seeded
    # with a copied checkpoint has none until its run writes its first one.
    [[ -f "$root/$name/manifest.json" ]] || continue
    for ckpt in "$root/$name"/model_*.pt; do
      [[ -e "$ckpt" ]] || continue
      n=$(basename "$ckpt" .pt)
      n=${n#model_}
      [[ "$n" =~ ^[0-9]+$ ]] || continue
      (( n >= from && n % every == 0 )) || continue
      [[ -f "$out/eval_${name}_$n.json" || -f "$out/eval_${name}_$n.failed" ]] || todo+=("$name:$n")
    done
  done
  if (( ${#todo[@]} )); then
    sleep 5  # a checkpoint being written when the loop looked
    for name in "${names[@]}"; do
      pid_file="$root/$name/pid"
      if [[ -f "$pid_file" ]] && kill -0 "$(cat "$pid_file")" 2>/dev/null; then
        paused+=("$(cat "$pid_file")")
      fi
    done
    if (( ${#paused[@]} )); then
      kill -STOP "${paused[@]}"
    fi
    for item in "${todo[@]}"; do
      name=${item%:*} n=${item#*:}
      json="$out/eval_${name}_$n.json"
      if $train eval-walking --policy "$root/$name/model_$n.pt" --trials "$trials" \
          --output "$json" >"$out/eval_${name}_$n.log" 2>&1; then
        "$python" "$here/eval_table.py" --no-header "$json" >>"$out/summary.md" ||
          echo "no summary row for $json (is PYTHON=$python the environment of $train?)" >&2
      else
        echo "evaluation of $name model_$n failed: see $out/eval_${name}_$n.log" >&2
        touch "$out/eval_${name}_$n.failed"  # not retried
      fi
    done
    resume
  fi
  [[ "${ONCE:-0}" == 1 ]] && exit 0
  sleep 30
done
