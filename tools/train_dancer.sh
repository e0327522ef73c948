#!/usr/bin/env bash
# The shipped dancer's recipe, start to end, resumable: paired data (once), training
# (resumed from the run's checkpoint when there is one), export, `bench dancer --quick`.
# Run it again after a stop (a session's end, --max-minutes, Ctrl-C): it picks up where
# it left off, and exports and benches once the chosen snapshot exists.
#
#   tools/train_dancer.sh                        # 2 CPU cores, one torch thread: ~1 h
#   MINUTES=50 tools/train_dancer.sh             # stop (checkpointed) after 50 minutes
#   DEVICE=cuda BATCH=64 STEPS=12000 tools/train_dancer.sh   # a GPU machine, one go
#
# Variables: RUN (run folder, default runs/dancer), SHARED (the shared data folder,
# default ../shared/data), STEPS (the schedule's length), EXPORT_STEP (the snapshot that
# is exported: the shipped dancer is step 1000 of 4500, the one that danced best in the
# show; later ones drifted more), PULL (the graph's pull toward the mean pose), BATCH,
# LR, MINUTES (0: no limit), DEVICE (auto, cpu, cuda), THREADS (torch threads on a CPU,
# default 1: the other core stays the show's).
set -euo pipefail
cd "$(dirname "$0")/.."

RUN=${RUN:-runs/dancer}
SHARED=${SHARED:-../shared/data}
STEPS=${STEPS:-4500}
EXPORT_STEP=${EXPORT_STEP:-1000}
PULL=${PULL:-0.3}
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

# 3. Export the chosen snapshot (validation L2 does not say how a model dances) with the
#    pull that keeps it upright, and measure it as the show plays it.
livedance export "$snap" --pull "$PULL" --out "$RUN/dancer.onnx" --int8
livedance bench dancer --quick --json --model "$RUN/dancer.int8.onnx" \
  --motion "$SHARED/motion/cmu_subject05" --music "$MUSIC" > "$RUN/bench_quick.json"
echo "train_dancer: $RUN/dancer.int8.onnx; bench dancer --quick: $RUN/bench_quick.json"
