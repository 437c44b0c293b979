"""How far each pinch target lies from the hand's start, written to
docs/results/hand_pinch_distances.json. Run from the repository root with the venv active:

    python docs/results/hand_pinch_distances.py

The ring pinch is the one training goal no hand run reaches reliably (docs/hand.md); this asks
whether it is simply the farthest. Distances are from the fingertips after ``reset`` (the same
for every seed: HandReach's reset does not perturb the hand) to each goal of the default list
(``goals_per_finger = 2``, ``goal_seed = 0``; the first of each finger trains), in metres: the
norm over all 15 numbers, which is what the 1 cm success threshold reads, and per fingertip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from envs.hand import FINGERS, HandReach
from experiments.rundir import write_json

OUT = Path("docs/results/hand_pinch_distances.json")


def main() -> None:
    env = HandReach()
    starts = {seed: env.reset(seed=seed)[0]["achieved_goal"] for seed in (0, 1, 2)}
    start = starts[0]
    rows = []
    for goal, finger in zip(env.goals, env.goal_fingers, strict=True):
        per_tip = np.linalg.norm((goal - start).reshape(5, 3), axis=1)
        row = {
            "goal": env.goal_name(goal),
            "trains": any(np.array_equal(goal, g) for g in env.train_goals),
            "distance_m": float(np.linalg.norm(goal - start)),
            "per_fingertip_m": dict(zip(FINGERS, per_tip.round(5).tolist(), strict=True)),
            "finger": finger,
        }
        print(f"{row['goal']:<16} trains={row['trains']!s:<5} {row['distance_m']:.4f} m")
        rows.append(row)
    spread = max(float(np.abs(s - start).max()) for s in starts.values())
    env.close()
    write_json(OUT, {"start_differs_by_seed_m": spread, "goals": rows})


if __name__ == "__main__":
    main()
