"""Reports: each plot is written and draws the numbers it was given; tables hold them too."""

import matplotlib.figure
import numpy as np
import pandas as pd
import pytest

from sophy.reports import selection_report, training_plots


@pytest.fixture
def saved(monkeypatch):
    """The figures the reports save, kept for inspection (the PNGs are still written)."""
    figures = []
    real = matplotlib.figure.Figure.savefig

    def keep(fig, path, *args, **kwargs):
        figures.append(fig)
        return real(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return figures


def _png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000, path
    return data


def test_the_learning_curve_draws_the_eval_laps_and_the_reference(tmp_path, saved):
    evals = [{"minutes": 1.0, "best_lap_s": float("nan")}, {"minutes": 2.0, "best_lap_s": 130.0},
             {"minutes": 3.0, "best_lap_s": 125.0}, {"minutes": 4.0, "best_lap_s": 127.0}]
    path = training_plots.learning_curve(evals, 105.7, tmp_path / "curve.png")
    _png(path)
    ax = saved[-1].axes[0]
    laps, best, ref = ax.lines
    np.testing.assert_allclose(laps.get_xdata(), [2.0, 3.0, 4.0])  # the eval with no lap is not drawn
    np.testing.assert_allclose(laps.get_ydata(), [130.0, 125.0, 127.0])
    np.testing.assert_allclose(best.get_ydata(), [130.0, 125.0, 125.0])
    assert ref.get_ydata()[0] == 105.7 and "105.7" in ax.get_legend().get_texts()[-1].get_text()


def test_the_replay_histogram_stacks_its_tables(tmp_path, saved):
    hist = {"race_1v0": np.array([3.0, 1.0, 0.0, 2.0]), "grid_start": np.array([1.0, 1.0, 5.0, 0.0])}
    _png(training_plots.replay_by_position(hist, tmp_path / "replay.png"))
    bars = saved[-1].axes[0].patches
    heights = np.array([b.get_height() for b in bars]).reshape(2, 4)
    bottoms = np.array([b.get_y() for b in bars]).reshape(2, 4)
    np.testing.assert_allclose(heights, [hist["race_1v0"], hist["grid_start"]])
    np.testing.assert_allclose(bottoms[1], hist["race_1v0"])  # the second table sits on the first


def test_the_gap_plot_and_the_round_robin_table_hold_their_numbers(tmp_path, saved):
    gaps = np.array([[0.0, 0.5], [0.0, 1.0], [0.2, 0.0]])
    _png(selection_report.gap_to_leader(gaps, ["a", "b"], tmp_path / "gap.png"))
    lines = saved[-1].axes[0].lines
    np.testing.assert_allclose(lines[1].get_ydata(), [0.5, 1.0, 0.0])
    np.testing.assert_allclose(lines[0].get_xdata(), [0.0, 0.1, 0.2])
    cross = pd.DataFrame([[0, 18], [12, 0]], index=["a", "b"], columns=["a", "b"])
    _png(selection_report.cross_table(cross, tmp_path / "cross.png"))
    texts = [t.get_text() for t in saved[-1].axes[0].texts]
    assert texts == ["0", "18", "12", "0"]


def test_the_pareto_plot_marks_the_frontier(tmp_path, saved):
    table = pd.DataFrame({"candidate": ["a", "b", "c"], "best_lap_s": [110.0, 112.0, np.nan],
                          "off_course_s": [3.0, 0.0, 9.0], "collisions": [0, 1, 2], "pareto": [True, True, False]})
    _png(selection_report.pareto_scatter(table, tmp_path / "pareto.png"))
    ax = saved[-1].axes[0]
    dominated, front = ax.collections[:2]
    np.testing.assert_allclose(front.get_offsets(), [[110.0, 3.0], [112.0, 0.0]])
    np.testing.assert_allclose(dominated.get_offsets(), [[112.0, 9.0]])  # no lap: drawn at the worst
    assert [t.get_text() for t in ax.texts] == ["a", "b", "c"]
