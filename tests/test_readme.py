"""The README's commands hold: every ``sophy ...`` line it shows parses through the CLI (Hydra's
commands compose and validate every run they describe; the others pass their argument parser),
every subcommand's ``--help`` exits 0, its Python example runs, and it stays short."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sophy.cli import args as cli_args
from sophy.cli.main import main
from sophy.sim import track_io

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def readme_commands() -> list[str]:
    """Each ``sophy`` command line of the README's shell blocks, its comment dropped."""
    out = []
    for block in _blocks("bash"):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("sophy "):
                out.append(line)
    return out


class _Parsed(Exception):
    pass


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A runs folder, a fetched TUM circuit and a user's CSV track, for the README's examples."""
    monkeypatch.setenv("SOPHY_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.setenv("SOPHY_CIRCUITS_DIR", str(tmp_path / "circuits"))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(track_io, "_CACHE", {})
    (tmp_path / "circuits").mkdir()
    a = np.linspace(0.0, 2 * np.pi, 300, endpoint=False)
    rows = "\n".join(f"{400 * np.cos(t):.4f},{250 * np.sin(t):.4f},5.0,5.0" for t in a)
    for path in (tmp_path / "circuits" / "Austin.csv", tmp_path / "Track.csv"):
        path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + rows + "\n")
    return tmp_path


def test_the_readme_is_short_and_shows_the_two_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 220
    assert "make demo" in text and "make test" in text
    for link in re.findall(r"\]\(((?:docs/)?[\w./-]+\.(?:md|png))", text):
        assert (README.parent / link).is_file(), link
    assert len(readme_commands()) >= 20


def test_every_sophy_command_in_the_readme_parses(sandbox, monkeypatch):
    from sophy.cli.hydra_entry import expand_track_path, overrides_of
    from sophy.cli.select import FRIENDLY
    from sophy.cli.select import validate as validate_select
    from sophy.cli.train import validate_overrides

    parse = cli_args.Parser.parse_args

    def parse_then_stop(self, argv=None, namespace=None):
        parse(self, argv, namespace)
        raise _Parsed

    monkeypatch.setattr(cli_args.Parser, "parse_args", parse_then_stop)
    checked = set()
    for line in readme_commands():
        argv = shlex.split(line.replace("path/to/Track.csv", str(sandbox / "Track.csv")))[1:]
        command, rest = argv[0], argv[1:]
        if any(a in ("--cfg", "--help") for a in rest):
            continue  # Hydra's own flags: the help test below, and test_train's --cfg run
        if command == "train":
            rest = expand_track_path(rest)
            validate_overrides(overrides_of(rest), any(a in ("-m", "--multirun") for a in rest))
        elif command == "select":
            validate_select(overrides_of(expand_track_path([FRIENDLY.get(a, a) for a in rest])))
        else:
            with pytest.raises(_Parsed):
                main(argv)
        checked.add(command)
    assert checked == {"train", "select", "race", "laps", "compare", "tracks", "env", "ui"}


@pytest.mark.parametrize("command", ["train", "select", "race", "laps", "compare", "tracks", "env", "ui"])
def test_every_subcommand_has_help(command):
    proc = subprocess.run([sys.executable, "-m", "sophy.cli.main", command, "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "usage" in proc.stdout.lower() or "==" in proc.stdout, proc.stdout[:500]


def test_the_python_examples_run(sandbox):
    for block in _blocks("python"):
        if "mlflow" in block:
            continue  # needs a champion: make demo makes one
        exec(compile(block, "README.md", "exec"), {})
