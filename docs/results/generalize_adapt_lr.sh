#!/usr/bin/env bash
# The adaptation's step size on three mazes, one seed each (seed 0; probes, not 5-seed
# studies): the 21x21 labyrinth (4 training goals, budget 100, ihrl and scratch) and the 25x25
# sixteen rooms (8 codes, budget 300, ihrl and scratch) at the previous default, the training's
# worker step size 0.5 (--adapt-lr 0), and at 1, the default since; the 31x31 36 rooms (8
# codes, budget 300, ihrl) at 1 (its 5 seeds at 0.5: rooms36 in generalize_rooms.json). The
# step-1 runs adapt the same trained runs as the step-0.5 ones (--run), the 36 rooms trains its
# own. Written to docs/results/generalize_adapt_lr.json. Run from the repository root with the
# venv active:
#   bash docs/results/generalize_adapt_lr.sh
set -euo pipefail
out=$(mktemp -d)
lab=(--maze docs/results/mazes/labyrinth.txt --train-goals 5,17 13,19 1,14 17,3 --codes 4)
rooms=(--maze sixteen_rooms --codes 8 --budget 300)
# the goal reward and the rules of the time (1000 and both rules the defaults since)
two=(--methods ihrl scratch --no-progress --adapt-goal-reward 1 --no-adapt-master-least-tried
  --no-adapt-explore-beyond-experience)
ihrl generalize grid "${lab[@]}" --seed 0 "${two[@]}" --adapt-lr 0 \
  --out "$out/labyrinth_4goals_adapt_lr0/seed0" > /dev/null
ihrl generalize grid --run "$out/labyrinth_4goals_adapt_lr0/seed0/train" "${two[@]}" \
  --adapt-lr 1 --out "$out/labyrinth_4goals_adapt_lr1/seed0" > /dev/null
ihrl generalize grid "${rooms[@]}" --seed 0 "${two[@]}" --adapt-lr 0 \
  --out "$out/sixteen_rooms_adapt_lr0/seed0" > /dev/null
ihrl generalize grid --run "$out/sixteen_rooms_adapt_lr0/seed0/train" --budget 300 "${two[@]}" \
  --adapt-lr 1 --out "$out/sixteen_rooms_adapt_lr1/seed0" > /dev/null
ihrl generalize grid --maze docs/results/mazes/rooms36.txt --codes 8 --budget 300 --seed 0 \
  --methods ihrl --adapt-lr 1 --adapt-goal-reward 1 --no-adapt-master-least-tried \
  --no-adapt-explore-beyond-experience --no-progress \
  --out "$out/rooms36_adapt_lr1/seed0" > /dev/null
python docs/results/merge_studies.py generalization "$out" docs/results/generalize_adapt_lr.json
rm -rf "$out"
