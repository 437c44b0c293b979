"""Figures (PNG) for people without a viewer: learning curves, code usage, code-coloured paths."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.episode import Episode
from envs.maze import MazeSpec


def code_colours(n_codes: int) -> np.ndarray:
    """One fixed RGB colour per code (shared with the rerun annotation context)."""
    cmap = plt.get_cmap("tab10" if n_codes <= 10 else "tab20")
    return np.array([cmap(i % cmap.N)[:3] for i in range(n_codes)])


def draw_maze(ax, spec: MazeSpec) -> None:
    ax.imshow(spec.walls, cmap="Greys", vmin=0, vmax=1.4, origin="upper")
    ax.set_xticks(range(spec.shape[1]))
    ax.set_yticks(range(spec.shape[0]))
    ax.tick_params(labelsize=6)


def draw_paths(ax, spec: MazeSpec, episodes, n_codes: int, title: str) -> None:
    """Tabular greedy episodes (state ids) on the maze, coloured by code."""
    from agents.tabular import visited_states

    draw_maze(ax, spec)
    cells = np.array(spec.free_cells)
    paths = [
        (cells[visited_states(spec, ep)][:, ::-1], ep.codes, cells[ep.goal][::-1])
        for ep in episodes
    ]
    sr, sc = spec.starts[0]
    draw_coloured_paths(ax, paths, n_codes, title, start=(sc, sr))


def draw_coloured_paths(ax, paths, n_codes: int, title: str, start=None) -> None:
    """Each path as segments coloured by the code that produced each step.

    ``paths``: (points (T+1, 2) as plot x, y; codes (T,); goal point) per episode.
    """
    colours = code_colours(n_codes)
    for k, (points, codes, goal) in enumerate(paths):
        jitter = (k % 5 - 2) * 0.06 if len(paths) > 1 else 0.0  # keep overlapping paths apart
        pts = np.asarray(points, dtype=float) + jitter
        codes = np.asarray(codes, dtype=np.int64)
        switches = np.flatnonzero(np.diff(codes)) + 1
        for i, j in zip(np.r_[0, switches], np.r_[switches, len(codes)], strict=True):
            ax.plot(pts[i : j + 1, 0], pts[i : j + 1, 1], color=colours[codes[i]], lw=2.2)
        ax.plot(*goal, marker="*", ms=12, color="gold", mec="k")
    if start is not None:
        ax.plot(*start, marker="o", ms=9, color="white", mec="k")
    handles = [
        plt.Line2D([], [], color=colours[c], lw=3, label=f"code {c}") for c in range(n_codes)
    ]
    ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title(title, fontsize=9)


def learning_curves(history: list[dict], n_codes: int, path: Path) -> None:
    x = [row["env_steps"] for row in history]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.2))
    axes[0].plot(x, [r["win_rate"] for r in history], label="win rate")
    axes[0].plot(x, [r["single_code_share"] for r in history], label="single-code share")
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].legend(fontsize=7)
    if any(r.get("median_path_ratio") is not None for r in history):
        axes[1].plot(x, [r["median_path_ratio"] or np.nan for r in history])
        axes[1].axhline(1.0, color="k", lw=0.6, ls="--")
        axes[1].set_title("median path / BFS optimum", fontsize=9)
    else:
        axes[1].plot(x, [r.get("median_steps_to_goal") or np.nan for r in history])
        axes[1].set_title("median steps to a reached goal", fontsize=9)
    for term in ("env", "posterior", "planner"):
        axes[2].plot(x, [r[f"train_return_{term}"] for r in history], label=term)
    axes[2].set_title("training return per term (unweighted)", fontsize=9)
    axes[2].legend(fontsize=7)
    mi = [r["mutual_information_nats"] for r in history]
    if any(v is not None for v in mi):
        axes[3].plot(x, [np.nan if v is None else v for v in mi], label="I(c; xi)")
        axes[3].axhline(np.log(n_codes), color="k", lw=0.6, ls="--", label="log K")
        axes[3].plot(x, [r["posterior_accuracy"] for r in history], label="posterior accuracy")
        axes[3].legend(fontsize=7)
    for ax in axes:
        ax.set_xlabel("env steps", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def code_usage(summary: dict, path: Path) -> None:
    table = np.array(summary["code_goal_contingency"], dtype=float)
    share = table / np.maximum(table.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.6 + 0.5 * table.shape[1], 1.0 + 0.4 * table.shape[0]))
    im = ax.imshow(share, cmap="viridis", vmin=0, vmax=1)
    ax.set_xticks(range(table.shape[1]), [f"c{c}" for c in range(table.shape[1])], fontsize=7)
    labels = [g if isinstance(g, str) else str(tuple(g)) for g in summary["train_goals"]]
    ax.set_yticks(range(table.shape[0]), labels, fontsize=7)
    ax.set_xlabel("latent code")
    ax.set_ylabel("goal")
    ax.set_title("code usage per goal (share of steps)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.05)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def training_figures(training, summary: dict, fig_dir: Path) -> None:
    """The tabular grid run's learning curves, code usage and greedy paths."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    learning_curves(training.history, training.config.codes, fig_dir / "learning_curves.png")
    code_usage(summary, fig_dir / "code_usage.png")
    fig, ax = plt.subplots(figsize=(6, 5))
    draw_paths(
        ax,
        training.spec,
        training.greedy(),
        training.config.codes,
        f"greedy paths to the training goals, {training.spec.name}",
    )
    fig.tight_layout()
    fig.savefig(fig_dir / "trajectories.png", dpi=110)
    plt.close(fig)


def world_paths(world, episodes: list[Episode]) -> tuple[list, tuple | None]:
    """Neural-run episodes as plot paths in the world's picture coordinates."""
    paths = [
        (world.plot_xy(np.asarray(ep.positions)), ep.codes, world.goal_point(ep.goal))
        for ep in episodes
    ]
    spec = getattr(world, "spec_maze", None)
    start = None if spec is None else tuple(float(v) for v in spec.starts[0][::-1])
    return paths, start


def neural_figures(training, summary: dict, fig_dir: Path) -> None:
    """The neural run's learning curves, code usage and greedy paths on its world."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    k = training.config.codes
    learning_curves(training.history, k, fig_dir / "learning_curves.png")
    code_usage(summary, fig_dir / "code_usage.png")
    world = training.eval_env.unwrapped
    fig, ax = plt.subplots(figsize=(6, 5))
    spec = getattr(world, "spec_maze", None)
    if spec is not None:
        draw_maze(ax, spec)
    elif hasattr(world, "arena_half_width"):
        half = world.arena_half_width
        ax.add_patch(plt.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, lw=2))
        ax.set_xlim(-half - 0.02, half + 0.02)
        ax.set_ylim(-half - 0.02, half + 0.02)
        ax.set_aspect("equal")
    paths, start = world_paths(world, training.greedy())
    title = f"greedy paths to the training goals, {summary['world']} ({summary['method']})"
    if summary["world"] == "hand":
        title += ": thumb tip (x, y)"
    draw_coloured_paths(ax, paths, k, title, start=start)
    fig.tight_layout()
    fig.savefig(fig_dir / "trajectories.png", dpi=110)
    plt.close(fig)
    if summary["world"] == "hand" and training.hierarchical:
        fingertip_table(summary, fig_dir / "fingertip_motion.png")
        hand_frames(training, fig_dir)


def fingertip_table(summary: dict, path: Path) -> None:
    motion = np.array(summary["fingertip_motion_m_per_code"]) * 100
    fig, ax = plt.subplots(figsize=(5, 1.2 + 0.4 * len(motion)))
    im = ax.imshow(motion, cmap="magma")
    ax.set_xticks(range(5), summary["fingertips"], fontsize=7)
    ax.set_yticks(range(len(motion)), [f"code {c}" for c in range(len(motion))], fontsize=7)
    middle = (motion.min() + motion.max()) / 2
    for (i, j), v in np.ndenumerate(motion):
        colour = "k" if v > middle else "w"  # readable on the bright cells too
        ax.text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=6, color=colour)
    ax.set_title("fingertip travel per episode under each code (cm)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.05)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def hand_frames(training, fig_dir: Path, frames: int = 5) -> None:
    """A strip of rendered frames per code: the hand driven by that code to a training goal
    (hidden where the fingertip table hides it)."""
    from dataclasses import replace

    from agents.sb3 import CodeConditionedEnv
    from experiments.evaluate_neural import forced_codes_hide_goal
    from experiments.worlds import make_world

    try:
        settings = replace(training.config.world_settings(), render_mode="rgb_array")
        world = make_world(settings)
        env = CodeConditionedEnv(world, training.hierarchy, explore=False)
        hide = forced_codes_hide_goal(training.config)
        for c in range(training.config.codes):
            goal = world.train_goals[c % len(world.train_goals)]
            obs, _ = env.reset(seed=0, options={"goal": goal, "code": c, "hide_goal": hide})
            images, done = [world.render()], False
            while not done:
                action, _ = training.model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, _ = env.step(action)
                images.append(world.render())
                done = terminated or truncated
            pick = np.linspace(0, len(images) - 1, frames).round().astype(int)
            plt.imsave(fig_dir / f"hand_code_{c}.png", np.hstack([images[i] for i in pick]))
        env.take_episodes()
    except Exception as exc:  # no OpenGL context: the run is fine, only the pictures are missing
        print(f"warning: no hand frames ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl")


METHOD_COLOURS = {
    "ihrl": "tab:blue",
    "ihrl_uvfa": "tab:green",
    "mlsh_warmup": "tab:orange",
    "scratch_zero": "tab:brown",
    "scratch": "tab:red",
}


def generalization_figures(spec: MazeSpec, result: dict, fig_dir: Path) -> None:
    """The paper's figure 6 panels with every method overlaid, and per-cell heatmaps."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    budget = next(iter(result["methods"].values()))["budget"]
    figure6(result, budget, fig_dir / "figure6_generalization.png")
    solve_heatmaps(spec, result, budget, fig_dir / "episodes_to_solve_heatmaps.png")


def figure6(result: dict, budget: int, path: Path) -> None:
    """Episodes to solve per unseen goal, final success, win-rate and path-length curves."""
    methods = list(result["methods"])
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.4))
    for m in methods:
        rows = [g for g in result["per_goal"] if g["method"] == m]
        solve = [
            g["episodes_to_solve"] if g["episodes_to_solve"] is not None else budget + 1
            for g in rows
        ]
        colour = METHOD_COLOURS.get(m)
        axes[0].plot(range(len(rows)), solve, ".", color=colour, label=m, ms=4)
        axes[1].bar(m, np.mean([g["final_win_rate"] for g in rows]), color=colour)
        curves = result["curves"][m]
        axes[2].plot(curves["win_rate"], color=colour, label=m)
        axes[3].plot(
            [np.nan if v is None else v for v in curves["median_path_ratio"]], color=colour, label=m
        )
    axes[0].axhline(budget + 1, color="k", lw=0.5, ls=":")
    axes[0].set_ylim(bottom=0)
    axes[2].set_xlim(left=0)
    axes[3].set_xlim(left=0)
    axes[0].set(
        xlabel="unseen goal",
        ylabel="episodes to solve",
        yscale="symlog",
        title="updates to solve each goal (top line: not solved)",
    )
    axes[1].set(ylim=(0, 1.05), title="target reached after the budget")
    axes[1].tick_params(axis="x", labelsize=7)
    axes[2].set(
        xlabel="adaptation episodes",
        ylabel="greedy win rate",
        ylim=(-0.02, 1.02),
        title="win rate",
        xscale="symlog",
    )
    axes[3].set(
        xlabel="adaptation episodes",
        ylabel="median path / BFS",
        title="path length",
        xscale="symlog",
    )
    for ax in axes[[0, 2, 3]]:
        ax.legend(fontsize=7)
        ax.title.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def solve_heatmaps(spec: MazeSpec, result: dict, budget: int, path: Path) -> None:
    """Per method, the maze with each unseen goal's cell coloured by episodes to solve."""
    methods = list(result["methods"])
    fig, axes = plt.subplots(1, len(methods), figsize=(4 * len(methods), 3.8), squeeze=False)
    for ax, m in zip(axes[0], methods, strict=True):
        grid = np.full(spec.shape, np.nan)
        for g in result["per_goal"]:
            if g["method"] == m:
                e = g["episodes_to_solve"]
                grid[tuple(g["goal"])] = budget + 1 if e is None else e
        ax.imshow(spec.walls, cmap="Greys", vmin=0, vmax=1.4)
        im = ax.imshow(
            grid, cmap="magma_r", norm=matplotlib.colors.SymLogNorm(1, vmin=0, vmax=budget + 1)
        )
        for r, c in result["train_goals"]:
            ax.plot(c, r, marker="*", color="cyan", ms=10, mec="k")
        ax.set_title(f"{m}: episodes to solve", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes[0].tolist(), fraction=0.03)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study_curves(rows: list[dict], group: str, path: Path, metric: str = "win_rate") -> None:
    """Per ``row[group]`` (a method, a config), ``metric`` over env steps across its runs'
    ``metrics.jsonl``: the IQM and its 95 % bootstrap band at every evaluation all of them
    reached."""
    from experiments.rundir import read_history
    from experiments.stats import aggregate

    runs: dict[str, list[Path]] = {}
    for row in rows:
        runs.setdefault(row[group], []).append(Path(row["run_dir"]))

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for method, dirs in runs.items():
        histories = [read_history(d) for d in dirs]
        steps = sorted(set.intersection(*({r["env_steps"] for r in h} for h in histories)))
        if not steps:
            continue
        stats = [
            aggregate([next(r[metric] for r in h if r["env_steps"] == t) for h in histories])
            for t in steps
        ]
        iqm = [s["iqm"] for s in stats]
        low, high = ([s["ci"][i] for s in stats] for i in (0, 1))
        colour = METHOD_COLOURS.get(method)
        ax.plot(steps, iqm, color=colour, label=f"{method} (IQM, {len(dirs)} runs)")
        ax.fill_between(steps, low, high, color=colour, alpha=0.2)
    ax.set(xlabel="env steps", ylabel=metric.replace("_", " "), ylim=(-0.02, 1.02))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
