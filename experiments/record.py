"""``ihrl record RUN_DIR``: roll out a trained hierarchy and write a rerun recording (.rrd).

What a recording holds, on the timelines ``episode`` and ``step``:

* ``world/...``: the walls (grid and point maze) or the arena, training and held-out goals as
  labelled points (static);
* ``trajectories/epNNN``: each episode as line strips, one strip per run of one code, with
  ``class_ids`` = that code (one static ``AnnotationContext`` gives every code a colour and a
  label); ``trajectories/epNNN/switches`` marks the code switches;
* ``codes/code_K/epNNN``: the same strips filed per code, for the per-code views;
* ``agent``: the current position; ``posterior/code_K``: the posterior's belief q(K | xi);
  ``reward/env|posterior|planner``: each reward term, per step.

The blueprint lays out the map, the time series, and one tab per code. The file is written to a
temporary sibling and renamed at the end: an interrupted or failed recording leaves nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from agents.episode import TERMS
from experiments.config import ConfigError
from experiments.episodes import RecordedEpisode, neural_recorded, tabular_recorded
from experiments.plots import code_colours
from experiments.rundir import run_kind, user_mode


@dataclass
class WorldPicture:
    """The static part: walls as boxes (maze worlds) or an outline (arena), and the goals."""

    wall_centers: np.ndarray | None
    outline: np.ndarray | None
    train_goals: list[tuple[np.ndarray, str]]
    heldout_goals: list[tuple[np.ndarray, str]]
    flip_y: bool  # the arena's y points up; rerun's 2-D views point down


# --------------------------------------------------------------------- loading runs
def picture_of(training) -> WorldPicture:
    """The static picture of a run's world (tabular grid or any neural world)."""
    if not hasattr(training, "eval_env"):
        return maze_picture(training.spec, list(training.spec.goals), [])
    world = training.eval_env.unwrapped
    spec = getattr(world, "spec_maze", None)
    if spec is not None:
        return maze_picture(spec, world.train_goals, world.heldout_goals)
    if hasattr(world, "arena_half_width"):
        return free_picture(world, arena_outline(world.arena_half_width))
    return free_picture(world, None)  # the hand: goals at the thumb tip


def grid_episodes(run_dir: Path, n: int, seed: int) -> tuple[WorldPicture, list, int]:
    """Tabular run: the training goals in turn, from the start, then from random cells."""
    from agents.tabular import greedy_episodes
    from experiments.train_grid import load_run

    training = load_run(run_dir)
    spec, config = training.spec, training.config
    rng = np.random.default_rng(seed)
    goal_ids = training.train_goal_ids
    start = spec.index(spec.starts[0])
    others = np.setdiff1d(np.arange(spec.n_states), goal_ids)
    goals = np.array([goal_ids[i % len(goal_ids)] for i in range(n)])
    starts = np.array([start if i < len(goal_ids) else rng.choice(others) for i in range(n)])
    records = greedy_episodes(
        training.agent,
        spec,
        goals,
        config,
        training.posterior,
        config.time_limit(spec),
        starts=starts,
    )
    return picture_of(training), tabular_recorded(training, records), config.codes


def neural_episodes(run_dir: Path, n: int) -> tuple[WorldPicture, list, int]:
    """Neural run: the training goals, then the held-out goals, in turn."""
    from experiments.train_neural import load_run

    training = load_run(run_dir)
    world = training.eval_env.unwrapped
    pool = [*world.train_goals, *world.heldout_goals]
    episodes = neural_recorded(training, training.greedy([pool[i % len(pool)] for i in range(n)]))
    return picture_of(training), episodes, training.config.codes


def maze_picture(spec, train_goals: list, heldout_goals: list) -> WorldPicture:
    walls = np.argwhere(spec.walls)[:, ::-1].astype(float)

    def labelled(goals):
        return [(np.asarray(g, dtype=float)[::-1], str(tuple(g))) for g in goals]

    return WorldPicture(walls, None, labelled(train_goals), labelled(heldout_goals), False)


def free_picture(world, outline: np.ndarray | None) -> WorldPicture:
    """Worlds without a maze (arena, hand): the goals' picture points and names."""

    def labelled(goals):
        return [(world.goal_point(g), world.goal_name(g)) for g in goals]

    return WorldPicture(
        None, outline, labelled(world.train_goals), labelled(world.heldout_goals), True
    )


def arena_outline(half: float) -> np.ndarray:
    return np.array([[-half, -half], [half, -half], [half, half], [-half, half], [-half, -half]])


# --------------------------------------------------------------------- writing
def code_runs(points: np.ndarray, codes: np.ndarray) -> tuple[list[np.ndarray], list[int]]:
    """Split a path into strips of constant code (neighbouring strips share their end point)."""
    switches = np.flatnonzero(np.diff(codes)) + 1
    bounds = zip(np.r_[0, switches], np.r_[switches, len(codes)], strict=True)
    strips, ids = [], []
    for i, j in bounds:
        strips.append(points[i : j + 1])
        ids.append(int(codes[i]))
    return strips, ids


def blueprint(n_codes: int, hand: bool) -> rrb.Blueprint:
    world_map = rrb.Spatial2DView(
        name="map", origin="/", contents=["world/**", "trajectories/**", "agent"]
    )
    if hand:
        world_map = rrb.Vertical(world_map, rrb.Spatial3DView(name="fingertips", origin="hand"))
    return rrb.Blueprint(
        rrb.Horizontal(
            world_map,
            rrb.Vertical(
                rrb.TimeSeriesView(name="posterior belief q(c | xi)", origin="posterior"),
                rrb.TimeSeriesView(name="reward terms", origin="reward"),
            ),
            rrb.Tabs(
                *[
                    rrb.Spatial2DView(
                        name=f"code {c}", origin="/", contents=["world/**", f"codes/code_{c}/**"]
                    )
                    for c in range(n_codes)
                ]
            ),
            column_shares=[3, 2, 2],
        )
    )


def open_recording(path: Path, picture: WorldPicture, n_codes: int, hand: bool):
    """A recording stream saving to ``path``, with the annotation context and the world."""
    rec = rr.RecordingStream("ihrl", recording_id=path.stem)
    rec.save(path, default_blueprint=blueprint(n_codes, hand))
    flip = np.array([1.0, -1.0]) if picture.flip_y else np.ones(2)
    colours = (code_colours(n_codes) * 255).astype(np.uint8)
    rec.log(
        "/",
        rr.AnnotationContext(
            [(c, f"code {c}", tuple(int(v) for v in colours[c])) for c in range(n_codes)]
        ),
        static=True,
    )
    if picture.wall_centers is not None:
        centers = picture.wall_centers
        rec.log(
            "world/walls",
            rr.Boxes2D(centers=centers, half_sizes=np.full_like(centers, 0.5), colors=(90, 90, 90)),
            static=True,
        )
    if picture.outline is not None:
        rec.log(
            "world/arena",
            rr.LineStrips2D([picture.outline * flip], colors=(90, 90, 90)),
            static=True,
        )
    for name, goals in (("train", picture.train_goals), ("heldout", picture.heldout_goals)):
        if goals:
            rec.log(
                f"world/goals/{name}",
                rr.Points2D(
                    [g * flip for g, _ in goals],
                    labels=[label for _, label in goals],
                    colors=(240, 200, 0) if name == "train" else (160, 160, 160),
                    radii=0.12 if picture.wall_centers is not None else 0.004,
                ),
                static=True,
            )
    return rec, flip


def log_strips(rec, name: str, ep: RecordedEpisode, flip: np.ndarray) -> np.ndarray:
    """The episode's code-coloured strips, its switches and its per-code copies."""
    points = ep.points * flip
    strips, ids = code_runs(points, ep.codes)
    labels = [f"goal {ep.goal_label}"] * len(ids)
    rec.log(f"trajectories/{name}", rr.LineStrips2D(strips, class_ids=ids, labels=labels))
    switch_at = np.flatnonzero(np.diff(ep.codes)) + 1
    if len(switch_at):
        rec.log(
            f"trajectories/{name}/switches",
            rr.Points2D(points[switch_at], class_ids=ep.codes[switch_at], radii=0.15),
        )
    for strip, c in zip(strips, ids, strict=True):
        rec.log(f"codes/code_{c}/{name}", rr.LineStrips2D([strip], class_ids=[c]))
    return points


def write_recording(
    path: Path, picture: WorldPicture, episodes: list[RecordedEpisode], n_codes: int
) -> None:
    hand = any(ep.fingertips is not None for ep in episodes)
    rec, flip = open_recording(path, picture, n_codes, hand)
    step = 0
    for e, ep in enumerate(episodes):
        rec.set_time("episode", sequence=e)
        rec.set_time("step", sequence=step)
        points = log_strips(rec, f"ep{e:03d}", ep, flip)
        steps = step + np.arange(len(ep.codes))
        index = [
            rr.TimeColumn("step", sequence=steps),
            rr.TimeColumn("episode", sequence=[e] * len(steps)),
        ]
        rec.send_columns(
            "agent",
            indexes=index,
            columns=rr.Points2D.columns(positions=points[1:], class_ids=ep.codes),
        )
        for term, values in zip(TERMS, ep.rewards.T, strict=True):  # as the worker learned them
            rec.send_columns(
                f"reward/{term}", indexes=index, columns=rr.Scalars.columns(scalars=values)
            )
        if ep.log_q is not None:
            belief = np.exp(ep.log_q)
            for c in range(n_codes):
                rec.send_columns(
                    f"posterior/code_{c}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=belief[:, c]),
                )
        if ep.fingertips is not None:
            from envs.hand import FINGERS

            for t, tips in enumerate(ep.fingertips[1:]):
                rec.set_time("step", sequence=step + t)
                rec.log("hand/fingertips", rr.Points3D(tips, labels=list(FINGERS), radii=0.004))
        step += len(ep.codes)
    rec.flush()
    rec.disconnect()


def save_training_recording(training, run_dir: Path) -> Path:
    """``training.rrd`` of a run that kept snapshots (``record_training = true``)."""
    path = run_dir / "training.rrd"
    picture = picture_of(training)
    write_training_recording(path, picture, training.snapshots, training.config.codes)
    os.chmod(path, user_mode())
    return path


def write_training_recording(
    path: Path, picture: WorldPicture, snapshots: list, n_codes: int
) -> None:
    """How the codes emerge: each evaluation's greedy episodes on the ``train_step`` timeline
    (env steps), one entity per goal, so scrubbing the timeline replays the training."""
    tmp = path.with_name(f".{path.name}.tmp")
    rec, flip = open_recording(tmp, picture, n_codes, hand=False)
    for env_steps, episodes in snapshots:
        rec.set_time("train_step", sequence=env_steps)
        for i, ep in enumerate(episodes):
            log_strips(rec, f"goal{i:02d}", RecordedEpisode(**ep), flip)
    rec.flush()
    rec.disconnect()
    os.replace(tmp, path)


def record(run_dir: Path, out: Path | None, episodes: int, spawn: bool, seed: int = 0) -> Path:
    """Write the recording of ``episodes`` greedy episodes; returns the .rrd path."""
    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    run_dir = Path(run_dir)
    kind = run_kind(run_dir)  # checked before anything is written
    out = Path(out) if out else run_dir / "trajectories.rrd"
    if out.suffix != ".rrd" or out.is_dir():
        raise ConfigError(f"--out {str(out)!r} must be a file name ending in .rrd")
    if kind == "grid":  # the run is loaded (and checked) before anything is written
        picture, eps, n_codes = grid_episodes(run_dir, episodes, seed)
    else:
        picture, eps, n_codes = neural_episodes(run_dir, episodes)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=".rrd")
        os.close(fd)
    except OSError as exc:
        raise ConfigError(f"cannot write {str(out)!r}: {exc.strerror}") from None
    tmp = Path(tmp_name)
    try:
        write_recording(tmp, picture, eps, n_codes)
        os.chmod(tmp, user_mode())  # mkstemp makes it 0600; recordings are shared
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    if spawn:
        viewer = shutil.which("rerun")
        if viewer is None:
            raise ConfigError(f"recording written to {out}, but no rerun viewer is on PATH")
        subprocess.Popen([viewer, str(out)])
    return out
