#!/usr/bin/env bash
# The adapting hierarchy with and without its fresh code (`--adapt-fresh-code`: one untrained
# code, scratch's learner, tried among the trained ones), every other setting the default, on
# the two study mazes (their 4-goal configs) and on the two mazes of long shared corridors
# where the trained codes help most (the 21x21 labyrinth and the 25x25 depth-first maze, the
# training goals of generalize_long_mazes.sh), 5 seeds, ihrl only: each seed trains once
# (NAME, the default ihrl) and its run adapts again with the fresh code (NAME_fresh_code). The
# fresh mazes' pair is in generalize_fresh_mazes.sh. Written to
# docs/results/generalize_fresh_code.json (by the goals' distance from the start:
# _by_distance.json). Run from the repository root with the venv active:
#   bash docs/results/generalize_fresh_code.sh            # every study
#   bash docs/results/generalize_fresh_code.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* "
study() {  # name, then the arguments that name the maze and its goals
  local name=$1; shift
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for s in 0 1 2 3 4; do
    ihrl generalize grid "$@" --seed "$s" --methods ihrl --out "$out/$name/seed$s" \
      --no-progress > /dev/null
    ihrl generalize grid --run "$out/$name/seed$s/train" --adapt-fresh-code --methods ihrl \
      --out "$out/${name}_fresh_code/seed$s" --no-progress > /dev/null
  done
}
study open_4goals --config open_4goals
study four_rooms_4goals --config four_rooms_4goals
study labyrinth_4goals --maze docs/results/mazes/labyrinth.txt --codes 4 \
  --train-goals 5,17 13,19 1,14 17,3
study dfs25_4goals --maze docs/results/mazes/dfs25.txt --codes 4 \
  --train-goals 6,9 21,20 19,23 5,6
# parallel invocations merge in turn
flock /tmp/ihrl-generalize-fresh-code.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_fresh_code.json &&
  python docs/results/merge_studies.py by_distance $out \
    docs/results/generalize_fresh_code_by_distance.json"
rm -rf "$out"
