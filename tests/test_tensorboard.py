"""Every run writes TensorBoard events into its run directory; read them back."""

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from experiments.cli import main

CORRIDOR = "#########\n#G..S..G#\n#########\n"


def scalars(log_dir) -> dict:
    events = EventAccumulator(str(log_dir))
    events.Reload()
    return {tag: [e.value for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def test_a_grid_run_logs_every_evaluation_and_its_reward_terms(tmp_path):
    maze = tmp_path / "corridor.txt"
    maze.write_text(CORRIDOR)
    run = tmp_path / "run"
    argv = ["train", "grid", "--maze", str(maze), "--n-envs", "4", "--steps", "60", "--codes", "2"]
    assert main([*argv, "--eval-every", "20", "--solved-patience", "0", "--out", str(run)]) == 0
    logged = scalars(run / "tb")
    for tag in ("eval/win_rate", "eval/mutual_information_nats", "eval/train_return_posterior"):
        assert len(logged[tag]) == 3, tag
    assert {"eval/code_share/0", "eval/code_share/1", "eval/posterior_loss"} <= set(logged)


def test_a_neural_run_logs_sb3_and_the_hierarchys_terms(arena_run):
    rows = scalars(arena_run / "tb")
    assert len(rows["eval/win_rate"]) == 2  # 600 steps, an evaluation every 300
    sb3 = scalars(next((arena_run / "tb" / "sb3").glob("*")).parent)
    assert {"hierarchy/posterior_loss", "hierarchy/master_eps"} <= set(sb3)
    assert any(tag.startswith("train/") for tag in sb3)  # SB3's own losses
