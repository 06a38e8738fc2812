#!/usr/bin/env bash
# The zsel demo on one machine: builds both nodes in release, starts the navigation node with
# the shipped weights (models/zsel-default, or --model DIR) and the simulator node on loopback
# DDS, runs episodes of a task with goals of one modality, and prints each episode and the
# aggregate table (success, SPL, SoftSPL).
#
#   scripts/demo.sh [--task objectnav|roomnav|imagenav|viewnav] [--modality label|sketch|audio|image|edgemap]
#                   [--episodes N] [--split val|test|train] [--seed K] [--max-steps N]
#                   [--mode lockstep|realtime] [--rate HZ] [--model DIR]
#                   [--record DIR] [--rerun FILE.rrd] [--results FILE.json]
#
# ROS_DOMAIN_ID is honoured; unset, a random domain in 100..199 keeps the demo to itself.
set -euo pipefail
cd "$(dirname "$0")/.."

task=objectnav
modality=""
episodes=5
split=val
seed=0
max_steps=""
mode=lockstep
rate=10
model=models/zsel-default
record=""
rerun=""
results=""

usage() { sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; }
need() { [ $# -ge 2 ] || { echo "demo: $1 needs a value" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case "$1" in
    --task) need "$@"; task=$2; shift 2 ;;
    --modality) need "$@"; modality=$2; shift 2 ;;
    --episodes) need "$@"; episodes=$2; shift 2 ;;
    --split) need "$@"; split=$2; shift 2 ;;
    --seed) need "$@"; seed=$2; shift 2 ;;
    --max-steps) need "$@"; max_steps=$2; shift 2 ;;
    --mode) need "$@"; mode=$2; shift 2 ;;
    --rate) need "$@"; rate=$2; shift 2 ;;
    --model) need "$@"; model=$2; shift 2 ;;
    --record) need "$@"; record=$2; shift 2 ;;
    --rerun) need "$@"; rerun=$2; shift 2 ;;
    --results) need "$@"; results=$2; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "demo: unknown option $1" >&2; usage >&2; exit 2 ;;
  esac
done

if [ ! -f "$model/manifest.yaml" ]; then
  if [ "$model" = models/zsel-default ]; then
    echo "demo: the shipped weights are missing: $model/manifest.yaml does not exist." >&2
    echo "demo: train them (see README) or pass --model DIR with a model directory." >&2
  else
    echo "demo: model directory $model has no manifest.yaml." >&2
  fi
  exit 1
fi

echo "demo: building zsel_node and zsel_sim_bridge (release)..." >&2
cargo build --release -p zsel_node --bin zsel_node -p zsel_sim_bridge --bin zsel_sim_bridge >&2
bin="${CARGO_TARGET_DIR:-target}/release"

export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((100 + RANDOM % 100))}"
logs=$(mktemp -d "${TMPDIR:-/tmp}/zsel-demo.XXXXXX")
# Sampled actions: the shipped weights were evaluated that way (greedy pushes into walls).
node_args=(--model "$model" -p action_selection=sampled)
sim_args=(--task "$task" --split "$split" --episodes "$episodes" --seed "$seed" --mode "$mode" --rate "$rate")
[ -n "$modality" ] && sim_args+=(--modality "$modality")
[ -n "$max_steps" ] && sim_args+=(--max-steps "$max_steps")
[ -n "$results" ] && sim_args+=(--results "$results")
if [ -n "$record" ]; then mkdir -p "$record"; node_args+=(--record "$record/zsel_node.mcap"); fi
[ -n "$rerun" ] && node_args+=(--rerun "$rerun")

echo "demo: ROS_DOMAIN_ID=$ROS_DOMAIN_ID, model $model, task $task, modality ${modality:-(task default)}, $episodes episodes ($mode); node log $logs/zsel_node.log" >&2
"$bin/zsel_node" "${node_args[@]}" >"$logs/zsel_node.log" 2>&1 &
node_pid=$!
stop_node() {
  if kill -0 "$node_pid" 2>/dev/null; then
    kill -TERM "$node_pid" 2>/dev/null || true
    wait "$node_pid" 2>/dev/null || true
  fi
}
trap stop_node EXIT INT TERM

status=0
"$bin/zsel_sim_bridge" "${sim_args[@]}" || status=$?
if [ "$status" -ne 0 ]; then
  echo "demo: the simulator failed (exit $status); navigation node log:" >&2
  tail -n 20 "$logs/zsel_node.log" >&2
fi
exit "$status"
