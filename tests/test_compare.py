"""``ihrl compare``: one method's env steps to 0.9 success over another's, from sweep files."""

from __future__ import annotations

import json
from pathlib import Path

from experiments.cli import main


def sweep_file(path, method_steps: dict, first_seed: int = 0) -> str:
    """A sweep summary as ``ihrl sweep --results`` writes it: rows of method, seed, summary."""
    rows = [
        {
            "method": method,
            "seed": seed,
            "summary": {"steps_to_train_success_0_9": s, "steps_to_eval_success_0_9": s},
        }
        for method, steps in method_steps.items()
        for seed, s in enumerate(steps, start=first_seed)
    ]
    path.write_text(json.dumps({"rows": rows}))
    return str(path)


def test_compare_writes_the_ratio_of_medians_of_two_sweeps(tmp_path, capsys):
    hier = sweep_file(tmp_path / "h.json", {"ihrl": [60000, 65000, 70000, None, 65000]})
    both = sweep_file(tmp_path / "b.json", {"ihrl": [1], "flat_her": [50000, 50000, 65000]})
    out = tmp_path / "cmp" / "ratio.json"
    assert main(["compare", hier, both, "--method-b", "flat_her", "--results", str(out)]) == 0
    result = json.loads(out.read_text())
    exploring = result["ratios"]["steps_to_train_success_0_9"]
    assert exploring["medians"] == [65000.0, 50000.0] and exploring["ratio"] == 1.3
    assert exploring["never"] == [1, 0]
    assert (result["a"]["method"], result["b"]["method"]) == ("ihrl", "flat_her")
    table = out.with_suffix(".md").read_text()
    assert "| 65000 | 50000 | 1.3 [" in table and table in capsys.readouterr().out


def test_compare_refuses_what_it_cannot_read_in_one_line(tmp_path, refused):
    both = sweep_file(tmp_path / "b.json", {"ihrl": [1], "flat_her": [2]})
    other = tmp_path / "notes.json"
    other.write_text('{"rows": [1, 2]}')
    out = tmp_path / "r.json"
    refused(["compare", str(other), both, "--results", str(out)], "is not a sweep", never=out)
    refused(["compare", both, both], "holds methods ihrl, flat_her: name one with --method-a")
    refused(["compare", both, both, "--method-a", "mlsh"], "has no method 'mlsh'")
    refused(["compare", str(tmp_path / "gone.json"), both], "cannot read")
    args = ["--method-a", "ihrl", "--method-b", "flat_her", "--results", both]
    refused(["compare", both, both, *args], "would overwrite an input")
    assert json.loads((tmp_path / "b.json").read_text())["rows"][0]["method"] == "ihrl"


def test_a_sweep_with_the_flat_baseline_reports_every_method_over_it(tmp_path):
    from experiments.sweep import markdown

    path = sweep_file(tmp_path / "s.json", {"ihrl": [30000, 40000], "flat_her": [40000, 40000]})
    table = markdown("plus", json.loads(Path(path).read_text())["rows"], 0)
    assert "ihrl / flat_her median env steps [95 % bootstrap CI]: to 0.9 exploring 0.875 [" in table
    only = sweep_file(tmp_path / "o.json", {"ihrl": [30000]})
    assert "flat_her median" not in markdown("plus", json.loads(Path(only).read_text())["rows"], 0)


def test_a_metric_an_older_summary_lacks_is_not_measured_not_never_reached(tmp_path, capsys):
    new = sweep_file(tmp_path / "new.json", {"ihrl": [30000, 30000]})
    old = tmp_path / "old.json"
    rows = [{"method": "flat_her", "seed": 0, "summary": {"steps_to_train_success_0_9": 35000}}]
    old.write_text(json.dumps({"rows": rows}))
    out = tmp_path / "r.json"
    assert main(["compare", new, str(old), "--results", str(out)]) == 0
    ratios = json.loads(out.read_text())["ratios"]
    assert ratios["steps_to_eval_success_0_9"] is None
    assert ratios["steps_to_train_success_0_9"]["ratio"] == 30000 / 35000
    assert "| not measured | not measured | not measured |" in capsys.readouterr().out


def test_compare_merges_a_study_with_its_added_seeds_and_refuses_a_seed_twice(tmp_path, refused):
    first = sweep_file(tmp_path / "a.json", {"ihrl": [60000, 90000]})
    added = sweep_file(tmp_path / "a5.json", {"ihrl": [70000, 80000, 100000]}, first_seed=2)
    flat = sweep_file(tmp_path / "b.json", {"flat_her": [50000, 50000]})
    flat_more = sweep_file(tmp_path / "b5.json", {"ihrl": [1], "flat_her": [80000]}, first_seed=2)
    out = tmp_path / "r.json"
    argv = ["compare", first, flat, "--more-a", added, "--more-b", flat_more]
    assert main([*argv, "--method-b", "flat_her", "--results", str(out)]) == 0
    result = json.loads(out.read_text())
    assert (result["a"]["seeds"], result["b"]["seeds"]) == (5, 3)
    assert result["a"]["more_files"] == [added]
    assert result["ratios"]["steps_to_train_success_0_9"]["medians"] == [80000.0, 50000.0]
    assert f"({first} + {added}, 5 seeds)" in out.with_suffix(".md").read_text()
    refused(["compare", first, flat, "--more-a", first], f"seed 0 of ihrl is in both {first!r}")
    refused(["compare", first, flat, "--more-a", flat], "has no method 'ihrl'")
    refused([*argv, "--method-b", "flat_her", "--results", added], "would overwrite an input")


def test_more_files_given_with_the_flag_repeated_all_count(tmp_path):
    """``--more-b X --more-b Y`` merges both (argparse's plain store kept only Y)."""
    first = sweep_file(tmp_path / "a.json", {"ihrl": [60000]})
    flat = sweep_file(tmp_path / "b.json", {"flat_her": [50000]})
    more = [
        sweep_file(tmp_path / f"b{s}.json", {"flat_her": [70000]}, first_seed=s) for s in (1, 2)
    ]
    out = tmp_path / "r.json"
    argv = ["compare", first, flat, "--more-b", more[0], "--more-b", more[1]]
    assert main([*argv, "--results", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["b"]["seeds"] == 3 and result["b"]["more_files"] == more
