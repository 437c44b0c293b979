#!/usr/bin/env bash
# The hierarchy with the shipped defaults (half of the worker's relabels keep the code) over
# flat SAC + HER, env steps to 0.9 training success, each world's committed 5-seed studies.
# Run from the repository root: bash docs/results/compare_defaults.sh
set -euo pipefail
r=docs/results
# cmp A B NAME [more ihrl compare options]
cmp() {
  local a=$1 b=$2 name=$3
  shift 3
  ihrl compare "$r/$a.json" "$r/$b.json" --method-a ihrl --method-b flat_her --results "$r/compare_$name.json" "$@"
}
cmp sweep_point_maze_plus_keep_code sweep_point_maze_plus plus
cmp sweep_point_maze_u_keep_code sweep_point_maze_u_flat_rerun u_maze
cmp sweep_point_maze_pinwheel_keep_code sweep_point_maze_pinwheel pinwheel
cmp sweep_point_maze_fork_keep_code sweep_point_maze_fork fork
cmp sweep_point_maze_uneven_arms_keep_code sweep_point_maze_uneven_arms_flat5 uneven_arms
cmp sweep_point_arena_120k_ihrl sweep_point_arena_120k_flat arena_120k
# The uneven arms with ten seeds a side: the 5-seed studies above and their seeds 5-9 (ihrl
# sweep --first-seed 5), each side read as one set of seeds
cmp sweep_point_maze_uneven_arms_keep_code sweep_point_maze_uneven_arms_flat5 uneven_arms_10seeds \
  --more-a "$r/sweep_point_maze_uneven_arms_keep_code_seeds5_9.json" \
  --more-b "$r/sweep_point_maze_uneven_arms_flat_seeds5_9.json"
# The plus maze's seeds 5-9, both methods side by side; then ten seeds a side: flat's committed
# seeds 0-4 (2026-12-15) do not come out again on later machines, with this code or that day's
# 604e28d (its seed 0 reaches 0.9 exploring at 40k there, at 30k here), so flat's seeds 0-4
# were re-run (seed 0 as the check, 1-4 beside it); the hierarchy's committed seeds come out
# again (its seed 0 re-run is identical)
cmp sweep_point_maze_plus_keep_code_seeds5_9 sweep_point_maze_plus_flat_seeds5_9 plus_seeds5_9
cmp sweep_point_maze_plus_keep_code sweep_point_maze_plus_flat_seed0_check plus_10seeds \
  --more-a "$r/sweep_point_maze_plus_keep_code_seeds5_9.json" \
  --more-b "$r/sweep_point_maze_plus_flat_seeds1_4.json" \
  --more-b "$r/sweep_point_maze_plus_flat_seeds5_9.json"
# The pinwheel re-run (session 18): flat's committed seeds 0-4 (2026-12-15) do not come out
# again either (seed 0: 0.9 exploring at 55k there, at 70k here, with this code or theirs), so
# flat's seeds 0-4 were re-run (seed 0 as the check, 1-4 after it); five seeds a side, then ten
cmp sweep_point_maze_pinwheel_keep_code sweep_point_maze_pinwheel_flat_seed0_check pinwheel_rerun \
  --more-b "$r/sweep_point_maze_pinwheel_flat_seeds1_4.json"
cmp sweep_point_maze_pinwheel_keep_code sweep_point_maze_pinwheel_flat_seed0_check pinwheel_10seeds \
  --more-a "$r/sweep_point_maze_pinwheel_keep_code_seeds5_9.json" \
  --more-b "$r/sweep_point_maze_pinwheel_flat_seeds1_4.json" \
  --more-b "$r/sweep_point_maze_pinwheel_flat_seeds5_9.json"
