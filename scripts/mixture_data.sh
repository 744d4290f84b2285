#!/usr/bin/env bash
# Write the building-family mixtures the later stages and comparisons train and select on, each
# only when missing (data/NAME/summary.json):
#   train105  8000 dialogs on 240 buildings of the eight families in five map styles, one answer
#             in five with a wrong fact (stage 8's training data);
#   train107  the same at seed 107, worded by the template and phrase banks 1 and 2 (bank3 held
#             out), a third of the turns rambled, shortened, misspelt or reordered (stage 9's);
#   train110  train107's command at seed 110 with four in eleven buildings of the hallway family
#             (stage 10's readers and dialogs);
#   train120  train110's command at seed 120 with 4000 dialogs (stage 11's readers and dialogs);
#   train140  train120's command at seed 140 with two in thirteen buildings of the hallway family
#             and four of `branch`, the corridor tree (round 62's);
#   train146  train140's command at seed 146 (round 63's);
#   train147  train140's command at seed 147 on 1,000 buildings, four dialogs each (round 70's);
#   fam74     seed 74's family mixture, 240 unseen episodes (stage 8's selection set; its grey
#             maps added later, episodes untouched);
#   fam74w    the same worded as train107 (stage 9's);
#   famN      any other seed N: 240 unseen episodes of the eight families, floor plans (a fresh
#             scoring root).
#   scripts/mixture_data.sh NAME...
set -euo pipefail
cd "$(dirname "$0")/.."
FAMILIES=hallway,apartment,double,lplate,office,school,ward,warehouse
STYLES=floorplan,occupancy,slam,grey,mono
BRANCHED=hallway,$FAMILIES,branch,branch,branch,branch   # two in thirteen hallway, four branch
WORDED=(--wording template,bank1,bank2 --speech-share 0.3)
training() {     # training SEED [dialoc synth arguments]
  local seed=$1
  shift
  .venv/bin/dialoc synth --out "data/train$seed" --seed "$seed" --train-buildings 240 \
    --train-episodes 8000 --val-seen-episodes 100 --val-unseen-buildings 2 \
    --val-unseen-episodes 40 --test-buildings 1 --test-episodes 10 --families "$FAMILIES" \
    --map-styles "$STYLES" --wrong-answer-share 0.2 "$@"
}
selection() {    # selection SEED NAME [dialoc synth arguments]
  local seed=$1 name=$2
  shift 2
  .venv/bin/dialoc synth --out "data/$name" --seed "$seed" --preset small \
    --val-unseen-buildings 16 --val-unseen-episodes 240 --families "$FAMILIES" "$@"
}
for name in "$@"; do
  [ -f "data/$name/summary.json" ] && continue
  case $name in
    train105) training 105 ;;
    train107) training 107 "${WORDED[@]}" ;;
    train110) training 110 "${WORDED[@]}" --families "hallway,hallway,hallway,$FAMILIES" ;;
    train120) training 120 "${WORDED[@]}" --families "hallway,hallway,hallway,$FAMILIES" \
      --train-episodes 4000 ;;
    train140|train146) training "${name#train}" "${WORDED[@]}" --families "$BRANCHED" \
      --train-episodes 4000 ;;
    train147) training 147 "${WORDED[@]}" --families "$BRANCHED" --train-episodes 4000 \
      --train-buildings 1000 ;;
    fam74) selection 74 fam74 --map-styles floorplan,occupancy,slam,mono
      .venv/bin/dialoc synth --out data/fam74 --only-maps --map-styles grey ;;
    fam74w) selection 74 fam74w --map-styles floorplan,occupancy "${WORDED[@]}" ;;
    fam[0-9]*) selection "${name#fam}" "$name" --map-styles floorplan ;;
    *) echo "scripts/mixture_data.sh: $name: expected train105, train107, train110, train120, train140, train146, train147, fam74, fam74w or famN" >&2
       exit 2 ;;
  esac
done
