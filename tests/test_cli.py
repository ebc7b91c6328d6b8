"""The sophy command: tracks list/show, and bad input exits 2 with one line."""

import subprocess
import sys
from pathlib import Path

from sophy.cli.main import main


def test_tracks_list(capsys):
    assert main(["tracks", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("seaside", "maggiore", "sarthe", "oval"):
        assert name in out


def test_tracks_show_writes_map(capsys):
    assert main(["tracks", "show", "oval"]) == 0
    out = capsys.readouterr().out
    assert "reference laps" in out and "gt3" in out
    path = Path(out.strip().splitlines()[-1].split("map: ")[1])
    assert path.is_file() and path.stat().st_size > 10_000


def test_bad_input_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2\n")
    for args in (["tracks", "show", "nowhere"], ["tracks", "show", str(bad)], ["tracks", "frobnicate"], ["nosuch"]):
        proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", *args], capture_output=True, text=True)
        assert proc.returncode == 2, args
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr


def test_env_describe_lists_every_feature_and_the_reward_table(capsys):
    from sophy.env.features import FeatureSpec
    from sophy.env.rewards import COMPONENTS

    assert main(["env", "describe", "--track", "sarthe"]) == 0
    out = capsys.readouterr().out
    for f in FeatureSpec.default().features:
        assert f.name in out
    for c in COMPONENTS:
        assert c in out
    assert "dunlop_chicane" in out


def test_env_describe_bad_track_exits_2():
    proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", "env", "describe", "--track", "nowhere"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "unknown track" in proc.stderr


def test_race_command_writes_results_replay_and_plots(tmp_path, monkeypatch, tiny_run, capsys):
    import pandas as pd

    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path))
    run = tiny_run(tmp_path / "run", 1)
    ckpt = run / "checkpoints" / "epoch_0001" / "checkpoint.pt"
    assert main(["race", "--track", "oval", "ai", str(ckpt), "--no-video"]) == 0
    out = next((tmp_path / "race").iterdir())
    results = pd.read_csv(out / "results.csv")
    assert sorted(results["place"]) == [1, 2] and (out / "replay.npz").is_file() and (out / "gap_to_leader.png").is_file()
    incidents = pd.read_csv(out / "incidents.csv")
    printed = capsys.readouterr().out
    for row in results.itertuples():  # each car's penalties and warnings, as the stewards logged them
        label = f"{row.entry}@{row.grid}"
        assert (incidents["car"] == label).sum() >= row.penalties + row.warnings
        assert f"{label}: place {row.place} after penalties" in printed
        assert f"{row.penalties} penalties (+{row.penalty_s:.1f} s), {row.warnings} warnings" in printed
    assert main(["race", "--track", "oval", str(tmp_path / "missing.pt")]) == 2


def test_the_input_cases_of_the_readme_exit_2_with_one_line_and_leave_nothing(tmp_path):
    import numpy as np

    runs = tmp_path / "runs"
    open_line = tmp_path / "open.csv"
    t = np.linspace(0, np.pi, 200)
    open_line.write_text("\n".join(f"{650 * np.cos(a):.2f},{650 * np.sin(a):.2f},5,5" for a in t))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cases = [
        (["tracks", "show", str(open_line)], runs, "centre line is open"),
        (["train", "trainer.max_minutes=abc"], runs, "trainer.max_minutes: expected a number"),
        (["train", "cluster.num_cpus=0"], runs, "cluster.num_cpus"),
        (["train", "algo.critic_lr=1e6"], runs, "learning rates"),
        (["race", "models:/sophy-nope@champion", "ai"], runs, "no MLflow store"),
        (["select", "--round-robin"], runs, "no MLflow store"),
        (["train", "experiment=smoke"], blocker / "runs", "is not a folder"),
    ]
    for args, where, message in cases:
        env = {**__import__("os").environ, "SOPHY_RUNS_DIR": str(where)}
        proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", *args], capture_output=True, text=True, env=env)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and message in lines[0], (args, proc.stderr[-1500:])
        assert not runs.exists() or not any(p.name != "cache" for p in runs.iterdir()), (args, list(runs.iterdir()))
