#!/usr/bin/env bash
# The shipped dancer's recipe, start to end, resumable: paired data (once), training in
# two stages (each resumed from its checkpoint when there is one), export, `bench dancer
# --quick`. Run it again after a stop (a session's end, --max-minutes, Ctrl-C): it picks
# up where it left off, and exports and benches once the chosen snapshots exist.
#
#   tools/train_dancer.sh                        # 2 CPU cores, one torch thread: ~1.5 h
#   MINUTES=50 tools/train_dancer.sh             # stop (checkpointed) after 50 minutes
#   DEVICE=cuda BATCH=64 STEPS=12000 tools/train_dancer.sh   # a GPU machine, one go
#
# Stage 1 learns to continue its own motion (self-fed rollouts of 3 forecasts); its
# EXPORT_STEP snapshot is exported with the pull PULL (the previous release, 2026-12-21
# morning). Stage 2 fine-tunes that export with the graph's pull FINE_PULL in place and
# rollouts of 8 self-fed forecasts (160 frames): it learns to move against the pull
# that keeps it upright, so it dances faster than a pull added after training lets it.
# Its FINE_EXPORT_STEP snapshot is exported with FINE_EXPORT_PULL: the shipped dancer.
#
# Variables: RUN (run folder, default runs/dancer), SHARED (the shared data folder,
# default ../shared/data), STEPS (stage 1's schedule), EXPORT_STEP (1000 of 4500: later
# ones drifted more), PULL (0.3), FINE_STEPS (1500), FINE_PULL (0.15), FINE_EXPORT_STEP
# (1000: later ones folded or popped), FINE_EXPORT_PULL (0.12), BATCH, LR, MINUTES (0:
# no limit), DEVICE (auto, cpu, cuda), THREADS (torch threads on a CPU, default 1: the
# other core stays the show's).
set -euo pipefail
cd "$(dirname "$0")/.."

RUN=${RUN:-runs/dancer}
SHARED=${SHARED:-../shared/data}
STEPS=${STEPS:-4500}
EXPORT_STEP=${EXPORT_STEP:-1000}
PULL=${PULL:-0.3}
FINE_STEPS=${FINE_STEPS:-1500}
FINE_PULL=${FINE_PULL:-0.15}
FINE_EXPORT_STEP=${FINE_EXPORT_STEP:-1000}
FINE_EXPORT_PULL=${FINE_EXPORT_PULL:-0.12}
BATCH=${BATCH:-16}
LR=${LR:-5e-4}
MINUTES=${MINUTES:-0}
DEVICE=${DEVICE:-auto}
THREADS=${THREADS:-1}
MUSIC="$SHARED/music"
PAIRS="$RUN/pairs"

# 1. Paired data: every clip time-warped onto demo and real music (0.8-1.25x), mirrored;
#    held out: 05_15, 05_16, salsa trial 14, the demo seeds >= 1000 and "Vibe Ace".
if [ ! -f "$PAIRS/modern/splits/val.txt" ]; then
  livedance pairs --motion "$SHARED/motion/cmu_subject05" --out "$PAIRS/modern" \
    --exclude 05_01 --val-motion 05_15 05_16 --per-motion 10 \
    --music "$MUSIC/Karissa_Hobbs_-_Lets_Go_Fishin.ogg" \
    --val-music "$MUSIC/Kevin_MacLeod_-_Vibe_Ace.ogg"
fi
if [ ! -f "$PAIRS/salsa/splits/val.txt" ]; then
  # at its true 60 FPS (the shared BVH files are corrected); 4 pairings a clip: the
  # salsa is 7x as long as the modern dance, and the sampler balances the two styles
  livedance pairs --motion "$SHARED/motion/cmu_salsa" --out "$PAIRS/salsa" \
    --val-motion 60_14 61_14 --per-motion 4 \
    --music "$MUSIC/Karissa_Hobbs_-_Lets_Go_Fishin.ogg" \
    --val-music "$MUSIC/Kevin_MacLeod_-_Vibe_Ace.ogg"
fi

# 2. Training (docs/model_card.md, "Training recipe"): the dancer preset, self-fed
#    rollouts of whole forecasts, windows drifted off the real poses, targets that
#    continue the window, speed terms.
resume=()
[ -f "$RUN/train/checkpoint.pt" ] && resume=(--resume)
OMP_NUM_THREADS=$THREADS livedance train --data "$PAIRS" --config dancer --out "$RUN/train" \
  "${resume[@]}" --device "$DEVICE" --steps "$STEPS" --batch-size "$BATCH" --lr "$LR" \
  --warmup 300 --val-every 250 --snapshot-every 500 --rollout 3 --rollout-stride 20 \
  --noise 0.1 --drift 0.5 --velocity-weight 1 --speed-weight 0.5 --blend 10 \
  --max-minutes "$MINUTES"

snap=$(printf "%s/train/snapshots/step%06d.pt" "$RUN" "$EXPORT_STEP")
if [ ! -f "$snap" ]; then
  echo "train_dancer: no step-$EXPORT_STEP snapshot yet; run it again to go on"
  exit 0
fi
# Stage 1's export (validation L2 does not say how a model dances): the pull that keeps
# it upright added to the graph.
[ -f "$RUN/stage1.onnx" ] || livedance export "$snap" --pull "$PULL" --out "$RUN/stage1.onnx"

# 3. Stage 2: the pull in place while it learns, long self-fed rollouts, speed terms.
resume=()
[ -f "$RUN/fine/checkpoint.pt" ] && resume=(--resume)
OMP_NUM_THREADS=$THREADS livedance train --data "$PAIRS" --init "$RUN/stage1.onnx" \
  --out "$RUN/fine" "${resume[@]}" --device "$DEVICE" --steps "$FINE_STEPS" \
  --batch-size "$BATCH" --lr 2e-4 --warmup 100 --val-every 250 --snapshot-every 250 \
  --rollout 8 --rollout-stride 20 --noise 0.1 --drift 0.5 --velocity-weight 1 \
  --speed-weight 1.0 --blend 10 --pull "$FINE_PULL" --max-minutes "$MINUTES"

fine=$(printf "%s/fine/snapshots/step%06d.pt" "$RUN" "$FINE_EXPORT_STEP")
if [ ! -f "$fine" ]; then
  echo "train_dancer: no stage-2 step-$FINE_EXPORT_STEP snapshot yet; run it again to go on"
  exit 0
fi

# 4. Export the chosen snapshot and measure it as the show plays it.
livedance export "$fine" --pull "$FINE_EXPORT_PULL" --out "$RUN/dancer.onnx" --int8
livedance bench dancer --quick --json --model "$RUN/dancer.int8.onnx" \
  --motion "$SHARED/motion/cmu_subject05" --music "$MUSIC" > "$RUN/bench_quick.json"
echo "train_dancer: $RUN/dancer.int8.onnx; bench dancer --quick: $RUN/bench_quick.json"
