"""How far each pinch target lies from the hand's start, written to
docs/results/hand_pinch_distances.json. Run from the repository root with the venv active:

    python docs/results/hand_pinch_distances.py

The ring pinch is the one training goal no hand run reaches reliably (docs/hand.md); this asks
whether it is simply the farthest, and whether the hand can hold it at all. Distances are from
the fingertips after ``reset`` (the same for every seed: HandReach's reset does not perturb the
hand) to each goal of the default list (``goals_per_finger = 2``, ``goal_seed = 0``; the first
of each finger trains), in metres: the norm over all 15 numbers, which is what the 1 cm success
threshold reads, and per fingertip. Reachability, two ways:

- ``kinematic_floor_m``: the closest any pose comes (least squares over the 24 hinge joints
  within their ranges and every tendon within its length range, which couples each finger's
  distal J0 to its J1; best of 8 seeded starts; contacts and actuators ignored, so no policy
  comes closer, as far as the starts find the best pose);
- ``held_m``: the closest a constant action held for 30 steps comes in the simulator itself
  (actuators, contacts and gravity included), from the action that aims each servo at the
  kinematic pose, refined by Powell (seeded, ``HELD_EVALUATIONS`` simulations): a pose a policy
  can reach, so an upper bound on the closest it can get.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import least_squares, minimize

from envs.hand import FINGERS, HandReach
from experiments.rundir import write_json

OUT = Path("docs/results/hand_pinch_distances.json")
HELD_STEPS, HELD_EVALUATIONS = 30, 3000


def fingertip_distances(offset: np.ndarray) -> np.ndarray:
    """The five fingertips' distances (m) in a 15-number offset between two goals."""
    return np.linalg.norm(offset.reshape(5, 3), axis=1)


def by_finger(distances: np.ndarray) -> dict[str, float]:
    return dict(zip(FINGERS, distances.round(5).tolist(), strict=True))


class Reach:
    """The hand's kinematics and its held poses, on one HandReach instance."""

    def __init__(self, env: HandReach) -> None:
        self.sim = env._env
        self.sim.reset(seed=0)
        m = self.model = self.sim.model
        hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        self.hinges, self.qpos = hinges, m.jnt_qposadr[hinges]
        self.low, self.high = m.jnt_range[hinges, 0], m.jnt_range[hinges, 1]
        self.start = self.sim.data.qpos[self.qpos].copy()
        self.tendons, self.tendon_low, self.tendon_high = self._tendons()
        self.actuated = [hinges.index(m.actuator_trnid[a][0]) for a in range(m.nu)]

    def _tendons(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every limited tendon as (coefficients over the hinges, low, high): the hand's tendons
        are fixed ones (a length that is a weighted sum of joint angles), and some couple a
        finger's distal J0 to its J1."""
        m = self.model
        limited = np.flatnonzero(m.tendon_limited)
        weights = np.zeros((len(limited), len(self.hinges)))
        for row, t in enumerate(limited):
            for w in range(m.tendon_adr[t], m.tendon_adr[t] + m.tendon_num[t]):
                weights[row, self.hinges.index(m.wrap_objid[w])] = m.wrap_prm[w]
        return weights, m.tendon_range[limited, 0], m.tendon_range[limited, 1]

    def tips(self, q: np.ndarray) -> np.ndarray:
        self.sim.data.qpos[self.qpos] = q
        mujoco.mj_kinematics(self.model, self.sim.data)
        return self.sim._get_achieved_goal()

    def kinematic_pose(self, goal: np.ndarray) -> np.ndarray:
        def residual(q):
            length = self.tendons @ q
            outside = np.maximum(length - self.tendon_high, 0) + np.maximum(
                self.tendon_low - length, 0
            )
            return np.concatenate([self.tips(q) - goal, 100 * outside])

        rng = np.random.default_rng(0)
        starts = [self.start] + [rng.uniform(self.low, self.high) for _ in range(7)]
        fits = [
            least_squares(residual, np.clip(s, self.low, self.high), bounds=(self.low, self.high))
            for s in starts
        ]
        return min(fits, key=lambda f: f.cost).x

    def held(self, action: np.ndarray, goal: np.ndarray) -> float:
        self.sim.reset(seed=0)
        self.sim.goal = goal.copy()
        for _ in range(HELD_STEPS):
            obs, *_ = self.sim.step(np.clip(action, -1.0, 1.0))
        return float(np.linalg.norm(obs["achieved_goal"] - goal))

    def measure(self, goal: np.ndarray) -> tuple[np.ndarray, float]:
        """The kinematic pose's miss per fingertip, and the held distance."""
        pose = self.kinematic_pose(goal)
        miss = fingertip_distances(self.tips(pose) - goal)
        ctrl = self.model.actuator_ctrlrange
        aim = (pose[self.actuated] - ctrl.mean(axis=1)) / ((ctrl[:, 1] - ctrl[:, 0]) / 2)
        fit = minimize(
            lambda a: self.held(a, goal),
            np.clip(aim, -1, 1),
            method="Powell",
            options={"maxfev": HELD_EVALUATIONS, "xtol": 1e-3},
        )
        return miss, float(fit.fun)


def main() -> None:
    env = HandReach()
    starts = {seed: env.reset(seed=seed)[0]["achieved_goal"] for seed in (0, 1, 2)}
    start = starts[0]
    reach = Reach(env)
    rows = []
    for goal, finger in zip(env.goals, env.goal_fingers, strict=True):
        row = {
            "goal": env.goal_name(goal),
            "trains": any(np.array_equal(goal, g) for g in env.train_goals),
            "distance_m": float(np.linalg.norm(goal - start)),
            "per_fingertip_m": by_finger(fingertip_distances(goal - start)),
            "finger": finger,
        }
        miss, row["held_m"] = reach.measure(goal)
        row["kinematic_floor_m"] = float(np.linalg.norm(miss))
        row["kinematic_floor_per_fingertip_m"] = by_finger(miss)
        print(
            f"{row['goal']:<16} trains={row['trains']!s:<5} {row['distance_m']:.4f} m, "
            f"floor {row['kinematic_floor_m']:.4f} m, held {row['held_m']:.4f} m",
            flush=True,
        )
        rows.append(row)
    spread = max(float(np.abs(s - start).max()) for s in starts.values())
    env.close()
    write_json(OUT, {"start_differs_by_seed_m": spread, "goals": rows})


if __name__ == "__main__":
    main()
