"""Lap telemetry (``sophy laps``): the section times add up to each lap, a driver that is the
teacher shows no delta anywhere, and bad input is a one-line error."""

import numpy as np
import torch

from sophy.agent.config import QRSACConfig
from sophy.agent.policy import Policy
from sophy.cli.main import main
from sophy.env.features import FeatureConfig, FeatureSpec
from sophy.scenarios.hybrid import HybridDriver
from sophy.selection.laps import compare_laps, gains_and_losses, gap_s, section_table
from sophy.sim.car import get_car


def teacher_as_driver(features: FeatureConfig, pace: float) -> HybridDriver:
    """A hybrid whose critics rate every action alike and whose margin gives the teacher each tie."""
    cfg = QRSACConfig(hidden=[16, 16], teacher_role="proposal", policy_dropout=0.0, proposal_margin=1.0)
    policy = Policy(FeatureSpec.default(features).size, 2, cfg)
    with torch.no_grad():
        for p in policy.critics.parameters():
            p.zero_()
    return HybridDriver(policy, teacher_pace=pace, track_name="oval")


def test_the_teacher_as_the_driver_laps_as_the_teacher_section_by_section(tracks):
    track, car = tracks["oval"], get_car("gt3")
    features = FeatureConfig(n_course_points=10, max_nearby=2)
    laps = compare_laps(track, car, teacher_as_driver(features, 0.9), features, teacher_pace=0.9)
    assert laps["driver"].clean and laps["teacher"].clean
    assert abs(laps["driver"].lap_s - laps["teacher"].lap_s) < 1e-6
    table = section_table(track, laps)
    assert list(table.section) == track.section_names()
    for name in ("driver", "teacher", "reference"):  # the sections tile the lap
        assert abs(table[f"{name}_s"].sum() - laps[name].lap_s) < 0.02 * laps[name].lap_s + 0.15, name
    assert np.abs(table.delta_teacher_s).max() < 1e-6
    assert (table.delta_reference_s > 0).all()  # nobody beats the point-mass limit anywhere
    stations = np.linspace(0, track.length_m, 50)
    assert np.abs(gap_s(laps, "teacher", stations)).max() < 1e-6
    assert gains_and_losses(table) == {"gains": [], "losses": []}


def test_laps_of_a_missing_checkpoint_is_a_one_line_error(tmp_path, capsys):
    assert main(["laps", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
