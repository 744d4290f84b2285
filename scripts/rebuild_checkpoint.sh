#!/usr/bin/env bash
# Rebuild the bundled DiaLoc-e checkpoint (the tiny-cpu-bayes recipe: 3 epochs, then resumed to
# 5 under a 5-epoch cosine, a warm restart; the selection kept epoch 4; then one epoch with the
# map encoder trained; then one more such epoch on 600 other buildings; then one on 600 more;
# then one with the rooms read from the map).
# On a 2-core CPU in fp32 the text features take about 15 minutes and an epoch about 30
# minutes. The bundled run trained its first two epochs under a 4-epoch schedule and was
# resumed for the third with train.epochs=3, so this script's 3-epoch first stage is close to
# it, not identical.
#   1. the training benchmark, seed 100: 300 buildings, 30000 episodes (skipped when it exists);
#   2. the selection benchmark, seed 3 (24 unseen buildings, 1000 episodes; skipped when it
#      exists): epochs are chosen on its valUnseen, Acc@5 under the acc5 decode;
#   3. the map encoder: the frozen, map-pre-trained ViT. `dialoc pretrain --preset tiny-cpu
#      --out runs/pretrain_maps` makes it from scratch (several hours in fp32); by default the
#      weights come out of the checkpoint bundled at commit 8a01682 (read with git show, so a
#      full clone is needed), whose ViT stayed as pre-trained since that recipe froze it
#      (VIT=runs/pretrain_maps/vit.pt to use your own);
#   4. tiny-cpu-bayes training, training seed 0, 3 epochs then resumed to 5;
#   5. its best checkpoint fine-tuned one epoch with the map encoder trained at a tenth of the
#      learning rate (training seed 1, about 40 minutes on 2 threads);
#   6. that checkpoint fine-tuned again the same way on a fresh benchmark, seed 101 (600
#      buildings; its first 15,000 dialogs, 25 per building; training seed 2, 980 steps,
#      about 45 minutes on 2 threads);
#   7. that checkpoint fine-tuned once more the same way on another fresh benchmark, seed 102
#      (600 buildings, 15,000 dialogs; training seed 4, 977 steps, about 40 minutes on 2
#      threads);
#   8. the room reader, trained on seed 104's rooms, and that checkpoint fine-tuned one epoch
#      on seed 104 with the rooms read from the map (model.room_facts, model.room_types), then
#      the object reader and two epochs with the rooms' furniture kinds too (stages 6 and 7);
#   9. that checkpoint one epoch on a mixture of building families, map styles and wrong
#      answers (seed 105; MX, stage 8), one on a second mixture in other words (seed 107; WL,
#      stage 9), then, with room and object readers trained on all five map styles, two on a
#      third mixture (seed 110; RX3, RX5, stage 10), then one more with the readers trained
#      longer (seed 120; RX8, stage 11);
#  10. readers for lidar maps, stage 11's trained on a fifth mixture's lidar-SLAM rooms, added
#      to it untrained (stage 12);
#  11. the fact filter's turn reader, trained on that mixture's dialogs, added at weight 1
#      (stage 13; from round 87 it also reads a room's neighbours through its doorways, a
#      corridor's doorway and the furniture stood near or on: stage 14), the result into the
#      package.
# Extra arguments go to `dialoc train` and win over the ones above, e.g. --set train.seed=1.
set -euo pipefail
cd "$(dirname "$0")/.."
VIT=${VIT:-runs/vit_from_bundled/vit.pt}
[ -f data/train100/summary.json ] || .venv/bin/dialoc synth --out data/train100 --seed 100 \
  --train-buildings 300 --train-episodes 30000 --val-seen-episodes 100 \
  --val-unseen-buildings 2 --val-unseen-episodes 40 --test-buildings 1 --test-episodes 10
[ -f data/train101/summary.json ] || .venv/bin/dialoc synth --out data/train101 --seed 101 \
  --train-buildings 600 --train-episodes 30000 --val-seen-episodes 100 \
  --val-unseen-buildings 2 --val-unseen-episodes 40 --test-buildings 1 --test-episodes 10
[ -f data/train102/summary.json ] || .venv/bin/dialoc synth --out data/train102 --seed 102 \
  --train-buildings 600 --train-episodes 15000 --val-seen-episodes 100 \
  --val-unseen-buildings 2 --val-unseen-episodes 40 --test-buildings 1 --test-episodes 10
[ -f data/synth3/summary.json ] || .venv/bin/dialoc synth --out data/synth3 --seed 3 \
  --val-unseen-buildings 24 --val-unseen-episodes 1000
# The pre-trained ViT as it was before any fine-tuning: the one inside the checkpoint bundled
# at commit $VIT_FROM, which froze it (the checkpoint bundled now has trained it further).
scripts/frozen_vit.sh "$VIT" "${VIT_FROM:-8a01682}"
.venv/bin/dialoc train --preset tiny-cpu-bayes --data data/train100 --out runs/bayes_post \
  --set model.vit_weights="$VIT" --set train.select_root=data/synth3 --set train.seed=0 \
  --set train.threads=1 --set train.paraphrase_p=0 --set train.epochs=3 "$@"
.venv/bin/dialoc train --preset tiny-cpu-bayes --data data/train100 --out runs/bayes_post --resume \
  --set model.vit_weights="$VIT" --set train.select_root=data/synth3 --set train.seed=0 \
  --set train.threads=1 --set train.paraphrase_p=0 --set train.epochs=5 "$@"
# One epoch from a checkpoint with its map encoder trained at a tenth of the learning rate:
#   fine_tune DATA OUT INIT SEED [dialoc train arguments]
fine_tune() {
  local data=$1 out=$2 init=$3 seed=$4
  shift 4
  .venv/bin/dialoc train --preset tiny-cpu-bayes --data "$data" --out "$out" \
    --set train.select_root=data/synth3 --set train.seed="$seed" \
    --set train.threads=2 --set train.paraphrase_p=0 --set train.epochs=1 \
    --set train.init="$init" --set train.encoder_lr_scale=0.1 \
    --set train.lr=2e-4 --set train.warmup_steps=200 "$@"
}
# Then that checkpoint (epoch 4) fine-tuned for one epoch with its map encoder trained,
fine_tune data/train100 runs/ft_enc runs/bayes_post/best.pt 1 --set model.vit_weights="$VIT" "$@"
# and that one once more, the same way, on the first 15,000 dialogs of seed 101's 600 buildings.
fine_tune data/train101 runs/ft_enc101 runs/ft_enc/best.pt 2 --set train.train_limit=15000 "$@"
# Last, on seed 102's 600 buildings, which no earlier stage saw.
fine_tune data/train102 runs/ft_enc102 runs/ft_enc101/best.pt 4 "$@"
# Then the rooms read from the map (issue 18's thirty-second round): the room reader trained on
# the rooms of seed 104's first 300 training buildings (both map styles, 8 epochs, about 25
# minutes), and that stage-4 checkpoint fine-tuned one epoch with the parsed room facts and the
# reader's room types written into its map tokens, its ViT frozen (lr 1e-3, the evidence loss
# at 1.0, training seed 6; 980 steps, about 20 minutes on 2 threads).
[ -f data/train104/summary.json ] || .venv/bin/dialoc synth --out data/train104 --seed 104 \
  --train-buildings 600 --train-episodes 15000 --val-seen-episodes 100 \
  --val-unseen-buildings 2 --val-unseen-episodes 40 --test-buildings 1 --test-episodes 10
.venv/bin/dialoc room-reader --data data/train104 --out runs/reader --held-out data/synth3 \
  --buildings 300 --epochs 8 --seed 0 --threads 1
.venv/bin/dialoc train --preset tiny-cpu-bayes --data data/train104 --out runs/PT \
  --set train.init=runs/ft_enc102/best.pt --set train.encoder_lr_scale=0 --set train.epochs=1 \
  --set train.seed=6 --set train.evidence_weight=1.0 --set train.lr=1e-3 \
  --set model.room_facts=true --set model.room_types=true \
  --set model.room_reader=runs/reader/reader.pt --set train.warmup_steps=200 \
  --set train.paraphrase_p=0 --set train.select_root=data/synth3 --set train.threads=2 "$@"
# Last (issue 18's thirty-sixth round), the object reader trained the same way on the furniture
# kinds in each room (about 25 minutes), and stage 5 fine-tuned one more epoch on the same
# buildings with the kinds it reads written into the rooms' cells (lr 5e-4, training seed 7;
# 978 steps, about 20 minutes on 2 threads).
.venv/bin/dialoc room-reader --data data/train104 --out runs/objects --held-out data/synth3 \
  --buildings 300 --epochs 8 --seed 0 --threads 1 --target objects
# furniture_stage OUT INIT SEED LR [--set ...]: one epoch on seed 104 with the furniture kinds.
furniture_stage() {
  local out=$1 init=$2 seed=$3 lr=$4
  shift 4
  .venv/bin/dialoc train --preset tiny-cpu-bayes --data data/train104 --out "$out" \
    --set train.init="$init" --set train.encoder_lr_scale=0 --set train.epochs=1 \
    --set train.seed="$seed" --set train.evidence_weight=1.0 --set train.lr="$lr" \
    --set model.room_facts=true --set model.room_types=true --set model.room_objects=true \
    --set model.room_object_reader=runs/objects/reader.pt --set train.warmup_steps=200 \
    --set train.paraphrase_p=0 --set train.select_root=data/synth3 --set train.threads=2 "$@"
}
furniture_stage runs/PO runs/PT/best.pt 7 5e-4 "$@"
# And (the thirty-ninth round) that checkpoint one more epoch on the same buildings, another
# shuffle (training seed 8) at half the rate (983 steps, about 21 minutes on 2 threads).
furniture_stage runs/PO2 runs/PO/best.pt 8 2.5e-4 "$@"
# And (the forty-first round, issue 40) that checkpoint one epoch on 4000 dialogs of a mixture:
# eight building families, five map styles, one wrong answer in a fifth of the dialogs (259
# steps, about 21 minutes on 2 threads), selected on seed 74's mixed set.
scripts/mixture_data.sh train105 fam74
# mixture_stage DATA OUT INIT LR SEED SELECT [--set ...]: one epoch on 4000 dialogs of a mixture.
mixture_stage() {
  local data=$1 out=$2 init=$3 lr=$4 seed=$5 select=$6
  shift 6
  .venv/bin/dialoc train --preset tiny-cpu-bayes --data "$data" --out "$out" \
    --set train.init="$init" --set model.room_facts=true --set model.room_types=true \
    --set model.room_objects=true --set train.encoder_lr_scale=0 --set train.epochs=1 \
    --set train.lr="$lr" --set train.warmup_steps=50 --set train.evidence_weight=1.0 \
    --set train.paraphrase_p=0 --set train.train_limit=4000 --set train.seed="$seed" \
    --set train.select_root="$select" --set train.val_limit=60 --set train.select_decode=acc5 \
    --set train.threads=2 --set train.map_style=mixed:floorplan,occupancy,slam,grey,mono "$@"
}
mixture_stage data/train105 runs/MX runs/PO2/best.pt 2.5e-4 9 data/fam74 "$@"
# And (the forty-eighth round) that checkpoint one epoch on 4000 dialogs of a second mixture
# (seed 107), its turns worded by the template and two of the three phrase banks (bank3 held
# out), a third of them rambled, shortened, misspelt or reordered, at lr 1e-4 (training seed 13).
scripts/mixture_data.sh train107 fam74w
mixture_stage data/train107 runs/WL runs/MX/best.pt 1.0e-4 13 data/fam74w "$@"
# Last (rounds 51 and 53), the room and object readers trained anew on the rooms of a third
# mixture (seed 110, four in eleven buildings of the hallway family) in all five map styles
# (8 epochs each, about 20 minutes), and that checkpoint two epochs with them: one on seed 110's
# first 4000 dialogs (training seed 17), one on its other 4000 (training seed 19).
scripts/mixture_data.sh train110
STYLES=floorplan,occupancy,slam,grey,mono
.venv/bin/dialoc room-reader --data data/train110 --held-out data/fam74 --target type \
  --styles "$STYLES" --out runs/readers/RT2 --threads 1
.venv/bin/dialoc room-reader --data data/train110 --held-out data/fam74 --target objects \
  --styles "$STYLES" --out runs/readers/RO2 --threads 1
readers=(--set model.room_reader=runs/readers/RT2/reader.pt
  --set model.room_object_reader=runs/readers/RO2/reader.pt)
mixture_stage data/train110 runs/RX3 runs/WL/best.pt 1.0e-4 17 data/fam74w "${readers[@]}" "$@"
mixture_stage data/train110 runs/RX5 runs/RX3/best.pt 1.0e-4 19 data/fam74w "${readers[@]}" \
  --set train.train_skip=4000 "$@"
# Last (round 57), the readers 8 more epochs each on the rooms of a fourth mixture (train110's
# command at seed 120, 4000 dialogs; about 12 minutes each), and stage 10 one epoch on that
# mixture's dialogs with them (training seed 21).
scripts/mixture_data.sh train120
.venv/bin/dialoc room-reader --data data/train120 --held-out data/fam74 --target type \
  --styles "$STYLES" --init runs/readers/RT2/reader.pt --out runs/readers/RT3 --threads 1
.venv/bin/dialoc room-reader --data data/train120 --held-out data/fam74 --target objects \
  --styles "$STYLES" --init runs/readers/RO2/reader.pt --out runs/readers/RO3 --threads 1
readers=(--set model.room_reader=runs/readers/RT3/reader.pt
  --set model.room_object_reader=runs/readers/RO3/reader.pt)
mixture_stage data/train120 runs/RX8 runs/RX5/best.pt 1.0e-4 21 data/fam74w "${readers[@]}" "$@"
# Last (round 82, stage 12), readers for lidar maps: RX8's room and object readers 6 more epochs
# each on the lidar-SLAM rooms of a fifth mixture (train140's command at seed 147 on 1,000
# buildings; about 12 and 14 minutes), added to RX8 untrained beside its own readers: the model
# reads the maps rooms.is_lidar_map calls lidar maps with them, every other map as RX8 does.
scripts/mixture_data.sh train147
.venv/bin/dialoc room-reader --data data/train147 --held-out data/fam74 --target type \
  --styles slam --epochs 6 --init runs/RX8/best.pt --out runs/readers/RTS
.venv/bin/dialoc room-reader --data data/train147 --held-out data/fam74 --target objects \
  --styles slam --epochs 6 --init runs/RX8/best.pt --out runs/readers/ROS
.venv/bin/python scripts/add_lidar_readers.py runs/RX8/best.pt runs/readers/RTS/reader.pt \
  runs/readers/ROS/reader.pt runs/stage12.pt
# Last (rounds 84-87, stages 13 and 14), the fact filter: a turn reader trained on train147's
# first 4000 dialogs (what each turn says of the room and its doorways, from its words; under a
# minute), carried by stage 12 at weight 1: the localizer adds its log evidence to the belief
# after each turn, and with the floor unknown weighs each floor's share by it (round 88).
.venv/bin/python scripts/fact_filter.py train --data data/train147 --out runs/turn_reader2.pt
.venv/bin/python scripts/add_fact_filter.py runs/stage12.pt runs/turn_reader2.pt runs/stage14.pt \
  1 --floors
mkdir -p dialoc_ros/checkpoints
cp runs/stage14.pt dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt
echo "bundled: dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt"
