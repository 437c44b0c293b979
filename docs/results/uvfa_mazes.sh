#!/usr/bin/env bash
# Every study pins --adapt-lr 0 (the training's worker step size, 0.5), --adapt-goal-reward 1,
# --no-adapt-master-least-tried and --no-adapt-explore-beyond-experience, the defaults when they
# ran (later commits made 1, 1000 and both rules the defaults; a study that names another value
# overrides the pin).
# Training with the defaults and UVFA zero-shot on mazes that are no built-in
# (docs/results/mazes/: winding corridors 15x15, two rooms 11x13, a 25x25 depth-first maze with
# a twentieth of its walls knocked through, a 25x25 maze of sixteen rooms with random doors and
# a 17x17 coiled corridor, one 126-move path; a 25x25 cellular-automaton cave and an 11x35 row of
# six rooms with one-cell doors, goals drawn at random; a 21x21 comb of ten dead-end teeth off
# one corridor and 23x23 concentric rings with one gap each, added after the others),
# as a new user would give them: `ihrl generalize grid --maze FILE --train-goals ... --codes N`,
# 4 and 8 training goals, 5 seeds, method ihrl_uvfa; the adaptation without its backward sweep
# and count bonus (made before they were the defaults; zero-shot and training do not use them);
# written to docs/results/uvfa_mazes.json.
# Run from the repository root with the venv active:
#   bash docs/results/uvfa_mazes.sh            # every study
#   bash docs/results/uvfa_mazes.sh NAME...    # only these; the file keeps the others' entries
set -euo pipefail
out=$(mktemp -d)
only=" $* "
study() {  # name, maze file, then the training goals
  local name=$1 maze=$2; shift 2
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for s in 0 1 2 3 4; do
    ihrl generalize grid --maze "$maze" --train-goals "$@" --codes $# --seed "$s" --adapt-lr 0 \
      --adapt-goal-reward 1 --no-adapt-master-least-tried --no-adapt-explore-beyond-experience \
      --methods ihrl_uvfa \
      --no-adapt-backward-sweep --adapt-count-bonus 0 \
      --out "$out/$name/seed$s" --no-progress > /dev/null
  done
}
study winding_4goals docs/results/mazes/winding.txt 1,13 13,13 9,1 5,9
study winding_8goals docs/results/mazes/winding.txt 1,13 13,13 9,1 5,9 13,1 3,3 11,7 7,12
study two_rooms_4goals docs/results/mazes/two_rooms.txt 1,11 9,1 9,11 4,8
study two_rooms_8goals docs/results/mazes/two_rooms.txt 1,11 9,1 9,11 4,8 2,3 7,4 6,10 3,9
study dfs25_4goals docs/results/mazes/dfs25.txt 6,9 21,20 19,23 5,6
study dfs25_8goals docs/results/mazes/dfs25.txt 6,9 21,20 20,9 5,6 5,5 3,3 14,9 19,23
study rooms25_4goals docs/results/mazes/rooms25.txt 8,11 21,15 23,21 6,22
study rooms25_8goals docs/results/mazes/rooms25.txt 8,11 21,15 23,21 7,8 6,22 3,20 15,17 20,8
study coil17_4goals docs/results/mazes/coil17.txt 12,13 8,11 15,9 7,15
study coil17_8goals docs/results/mazes/coil17.txt 15,5 7,11 1,6 15,9 13,8 3,3 11,15 8,5
study cave25_4goals docs/results/mazes/cave25.txt 18,22 13,4 22,14 12,4
study cave25_8goals docs/results/mazes/cave25.txt 22,11 12,2 3,1 22,14 20,7 6,6 18,19 12,19
study long11x35_4goals docs/results/mazes/long11x35.txt 7,28 5,21 9,20 5,8
study long11x35_8goals docs/results/mazes/long11x35.txt 9,16 5,5 1,10 9,19 8,15 2,8 7,25 5,17
study comb21_4goals docs/results/mazes/comb21.txt 18,3 18,13 18,19 10,9
study comb21_8goals docs/results/mazes/comb21.txt 18,3 18,13 18,19 10,9 12,5 6,17 15,11 1,19
study rings23_4goals docs/results/mazes/rings23.txt 11,11 21,21 7,7 3,19
study rings23_8goals docs/results/mazes/rings23.txt 11,11 21,21 7,7 3,19 19,3 15,15 1,12 9,5
# parallel invocations merge in turn
flock /tmp/ihrl-uvfa-mazes.lock \
  python docs/results/merge_studies.py uvfa "$out" docs/results/uvfa_mazes.json
rm -rf "$out"
