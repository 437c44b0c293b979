#!/usr/bin/env bash
# The generalisation protocol with the defaults on nine mazes drawn for this study and looked at
# only after it ran (`python docs/results/fresh_mazes.py docs/results/mazes` draws them): five
# 25x25 perfect mazes of short dead ends (randomised Prim), a braided 23x23 one, an 11x33 one,
# 2 x 4 rooms on 15x27 and 4 x 4 rooms on 25x25. The training goals are the files' G cells, as
# many codes as goals, 5 seeds, methods ihrl, ihrl_uvfa, scratch, scratch_zero; each seed's run
# then adapts again with the hierarchy's fresh code (NAME_fresh_code: `--adapt-fresh-code`,
# ihrl only). Written to
# docs/results/generalize_fresh_mazes.json (by the goals' distance from the start:
# _by_distance.json). Run from the repository root with the venv active:
#   bash docs/results/generalize_fresh_mazes.sh            # every study
#   bash docs/results/generalize_fresh_mazes.sh NAME...    # only these; the file keeps the others
set -euo pipefail
out=$(mktemp -d)
only=" $* "
study() {  # name (the maze file's), codes
  local name=$1 codes=$2
  [[ "$only" == "  " || "$only" == *" $name "* ]] || return 0
  for s in 0 1 2 3 4; do
    ihrl generalize grid --maze "docs/results/mazes/$name.txt" --codes "$codes" --seed "$s" \
      --methods ihrl ihrl_uvfa scratch scratch_zero --out "$out/$name/seed$s" --no-progress \
      > /dev/null
    ihrl generalize grid --run "$out/$name/seed$s/train" --adapt-fresh-code --methods ihrl \
      --out "$out/${name}_fresh_code/seed$s" --no-progress > /dev/null
  done
}
for s in 7 11 12 13 14; do study "prim25_s$s" 8; done
study braid23 4
study wide11x33 8
study rooms15x27 8
study rooms25_4x4 4
# parallel invocations merge in turn
flock /tmp/ihrl-generalize-fresh.lock sh -c "
  python docs/results/merge_studies.py generalization $out docs/results/generalize_fresh_mazes.json &&
  python docs/results/merge_studies.py by_distance $out \
    docs/results/generalize_fresh_mazes_by_distance.json"
rm -rf "$out"
