#!/usr/bin/env bash
# Side by side with BenchMARL: builds BenchMARL's venv (.venv-benchmarl), then runs on this CPU, one
# thread each:
#   our formation task (make train's config), FRAMES each: our TD3 (algo=td3_fast, make train's), our MAPPO, BenchMARL MAPPO / IPPO
#     tuned (our PPO's settings and network; peers.py says what that means); DEFAULT_FRAMES each:
#     BenchMARL MAPPO / IPPO at its defaults (about 2.5x slower per frame);
#   VMAS navigation, NAV_FRAMES each: BenchMARL MAPPO / IPPO / MADDPG / IDDPG at their defaults, and
#     (part ours-navigation) our TD3 and MAPPO at ours, with env=navigation (BenchMARL's task settings);
# and prints the table (benchmarks/benchmarl/table.py). Runs whose result.json exists are skipped,
# so a stopped comparison continues where it stopped; PARTS picks what runs (default: all five).
#   FRAMES=1000000 DEFAULT_FRAMES=300000 NAV_FRAMES=120000 SEEDS="0 1 2" PARTS="ours tuned" bash benchmarks/benchmarl/compare.sh
# REWARD is the formation task's reward on both sides: hold, the README table's (make train's until reward=hold_slot
# became the default); REWARD=hold_slot for today's default (its runs go to OUT=outputs/peers_hold_slot).
set -u
cd "$(dirname "$0")/../.."
FRAMES=${FRAMES:-1000000}
DEFAULT_FRAMES=${DEFAULT_FRAMES:-300000}
NAV_FRAMES=${NAV_FRAMES:-120000}
SEEDS=${SEEDS:-0}
REWARD=${REWARD:-hold}
OUT=${OUT:-outputs/peers$([ "$REWARD" = hold ] || echo "_$REWARD")}
PARTS=${PARTS:-"ours tuned defaults navigation ours-navigation"}
PEERS=.venv-benchmarl
export RL_WARNINGS=False WANDB_MODE=offline

make -s venv  # ours
if [ ! -x "$PEERS/bin/python" ]; then
  python3 -m venv "$PEERS" && "$PEERS/bin/pip" install -q -r benchmarks/benchmarl/requirements.txt || exit 1
fi

peer() {  # task algorithm settings frames seed
  local dir="$OUT/benchmarl_$1_$2_$3_$(($4 / 1000))k_s$5"
  [ -f "$dir/result.json" ] && return
  echo "== BenchMARL $2 ($3) on $1, $4 frames, seed $5"
  "$PEERS/bin/python" benchmarks/benchmarl/peers.py --task "$1" --algorithm "$2" --settings "$3" --frames "$4" \
    --seed "$5" --out "$dir" $([ "$1" = formation ] && echo "--formation-overrides reward=$REWARD") > "$dir.log" 2>&1 ||
    echo "   failed: see $dir.log"
}

ours() {  # task algorithm frames seed
  local dir="$OUT/ours_$1_$2_$(($3 / 1000))k_s$4" task=(reward="$REWARD") evaluation=()
  [ -f "$dir/result.json" ] && return
  # navigation: VMAS's scenario with BenchMARL's settings (conf/env/navigation.yaml), evaluated as peers.py does
  [ "$1" = navigation ] && task=(env=navigation) && evaluation=(eval.episodes=200 eval.seed=2024)
  echo "== ours $2 on $1, $3 frames, seed $4"
  .venv/bin/python train.py "${task[@]}" algo="$2" seed="$4" run.total_frames="$3" run.threads=1 run.time_limit_minutes=0 \
    run.progress=false hydra.run.dir="$dir" > "$dir.log" 2>&1 &&
  .venv/bin/python evaluate.py run="$dir" "${evaluation[@]}" eval.gif=false eval.name=final >> "$dir.log" 2>&1 &&
  .venv/bin/python benchmarks/benchmarl/table.py --result-of "$dir" "$2" "$4" || echo "   failed: see $dir.log"
}

mkdir -p "$OUT"
part() { [[ " $PARTS " == *" $1 "* ]]; }
for seed in $SEEDS; do
  if part ours; then for algo in td3_fast mappo; do ours formation "$algo" "$FRAMES" "$seed"; done; fi  # td3_fast: make train's TD3
  if part tuned; then for algo in mappo ippo; do peer formation "$algo" tuned "$FRAMES" "$seed"; done; fi
  if part defaults; then for algo in mappo ippo; do peer formation "$algo" default "$DEFAULT_FRAMES" "$seed"; done; fi
  if part navigation; then for algo in mappo ippo maddpg iddpg; do peer navigation "$algo" default "$NAV_FRAMES" "$seed"; done; fi
  if part ours-navigation; then for algo in td3_fast mappo; do ours navigation "$algo" "$NAV_FRAMES" "$seed"; done; fi
done
python3 benchmarks/benchmarl/table.py "$OUT"
