#!/usr/bin/env bash
# The generalisation protocol with every default (8 codes, the maze's 8 G cells the training
# goals) but a budget of 300 episodes, 5 seeds, methods ihrl, ihrl_uvfa and scratch, on a 41x41
# maze of 64 rooms (8 x 8 rooms of 4 x 4 cells, doors on a random spanning tree of the rooms
# plus 8 more; docs/results/mazes/rooms64.txt): a maze large enough to ask whether `ihrl`
# needs 10x fewer episodes where the fair `scratch` needs >= 100. Written to
# docs/results/generalize_rooms64.json (by the goals' distance from the start:
# generalize_rooms64_by_distance.json). Run from the repository root with the venv active:
#   bash docs/results/generalize_rooms64.sh
# IHRL_SEEDS="0" runs only these seeds (default 0 1 2 3 4); IHRL_PARALLEL=1 one seed at a
# time (default 2; a seed holds about 2 GB).
set -euo pipefail
out=$(mktemp -d)
parallel=${IHRL_PARALLEL:-2} seeds=${IHRL_SEEDS:-0 1 2 3 4}
running=0
for s in $seeds; do
  ihrl generalize grid --maze docs/results/mazes/rooms64.txt --codes 8 --budget 300 --seed "$s" \
    --methods ihrl ihrl_uvfa scratch --out "$out/rooms64/seed$s" --no-progress > /dev/null &
  if (( ++running % parallel == 0 )); then wait; fi
done
wait
python docs/results/merge_studies.py generalization "$out" docs/results/generalize_rooms64.json
python docs/results/merge_studies.py by_distance "$out" docs/results/generalize_rooms64_by_distance.json
rm -rf "$out"
