"""The pictures say what they mean: labels that never overlap or leave their panel, one
clearance scale for every envelope picture, traces on the rig's clock where dyf shows
beside dym, loads against the commanded pose, geometry measurements named by pose."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from analysis_support import gain_log
from matplotlib.figure import Figure

from campaign.analysis import load, points_table
from campaign.analysis.plots import plot_acquisition, plot_traces, rig_times_s
from campaign.analysis.stats import final_mask
from campaign.calibration.plot import draw_geometry_residuals, pose_labels
from campaign.planning import open_inputs, plan_matrix
from campaign.planning.plot_labels import label_places

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture
def figures(monkeypatch):
    """Every figure a plot function saves, kept for the test to look at."""
    saved = []
    real = Figure.savefig

    def keep(self, *args, **kwargs):
        saved.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return saved


def test_labels_never_overlap_and_never_leave_their_panel(tmp_path):
    fig = Figure(figsize=(4, 3), dpi=100)
    ax = fig.subplots()
    ax.set_xlim(0, 60)
    ax.set_ylim(-60, 0)
    # A grid of points 20 mm apart with long names, the last column at the right edge.
    xs, ys = np.meshgrid([0, 20, 40, 60], [0, -20, -40, -60])
    x, y = xs.ravel().astype(float), ys.ravel().astype(float)
    names = [f"GRID-M0.95-P1.1/{k + 1}" for k in range(len(x))]
    flagged = np.zeros(len(x), dtype=bool)
    flagged[5] = True
    drawn, places = label_places(ax, x, y, names, flagged)
    assert places == 16 and 0 < drawn < 16
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    boxes = [t.get_window_extent(renderer) for t in ax.texts]
    assert len(boxes) == drawn
    for k, box in enumerate(boxes):
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1
        assert frame.y0 <= box.y0 and box.y1 <= frame.y1
        assert not any(box.overlaps(other) for other in boxes[k + 1 :])
    # The flagged point is labelled first, in red.
    assert ax.texts[0].get_text() == "GRID-M0.95-P1.1/6" and ax.texts[0].get_color() == "#d62728"


def test_every_envelope_picture_has_one_clearance_scale(tmp_path, figures):
    from campaign.planning import draw_plan

    inputs = open_inputs(EXAMPLES / "store-separation.yaml", None)
    plan = plan_matrix(inputs.matrix, inputs.rig)
    written = draw_plan(inputs.rig, plan, tmp_path / "env.png")
    assert len(written) == 2 and len(figures) == 2  # theta 0 and theta 6
    ranges = []
    for fig in figures:
        bar = fig.axes[-1]  # the colour bar's axes
        ranges.append(bar.get_ylim())
    assert ranges[0] == ranges[1]
    assert ranges[0][1] > 30  # the theta 0 picture's far legs, on the theta 6 one's scale too


@pytest.fixture(scope="module")
def gain_points(tmp_path_factory):
    data = load([gain_log(tmp_path_factory.mktemp("plots"))])
    return data, points_table(data)


def test_traces_run_on_the_rig_clock_and_show_dyf_beside_dym(tmp_path, figures, gain_points):
    data, table = gain_points
    final = table[final_mask(table)]
    row = final.iloc[1]
    plot_traces(data.samples, row, tmp_path / "traces.png", "t")
    top = figures[0].axes[0]
    lines = {line.get_label(): line for line in top.get_lines()}
    t = lines["dx potentiometer"].get_xdata()
    # sim:inf ran in a fraction of a second of host time; the rig's clock took move_s.
    assert t[-1] == pytest.approx(row["move_s"] + row["settle_s"], rel=1e-9)
    dyf, dym = lines["dyf potentiometer"], lines["dym potentiometer"]
    assert dyf.get_linewidth() > 2 * dym.get_linewidth() and dym.get_linestyle() != "-"


def test_rig_times_spread_each_phase_over_its_logged_time():
    phases = np.array(["move"] * 4 + ["settle"] * 3)
    t = rig_times_s(phases, move_s=2.0, settle_s=1.0)
    assert list(t) == [0.5, 1.0, 1.5, 2.0, 2.0, 2.5, 3.0]


def test_acquired_values_are_plotted_against_the_commanded_pose(tmp_path, figures):
    final = pd.DataFrame(
        {
            "run": ["A", "A"],
            "commanded_x_mm": [0.0, 10.0],
            "commanded_y_mm": [-5.0, -5.0],
            "commanded_alpha_deg": [0.0, 2.0],
            "measured_x_mm": [0.001, 10.002],
            "measured_y_mm": [-5.001, -4.999],
            "measured_alpha_deg": [0.0004, 2.0007],
            "value_normal_force_N": [1.0, 3.0],
        }
    )
    plot_acquisition(final, tmp_path / "acq.png", "t")
    axes = figures[0].axes
    alpha = axes[2]
    xs = np.concatenate([c.get_offsets()[:, 0] for c in alpha.collections])
    assert sorted(xs) == [0.0, 2.0] and alpha.get_xlabel() == "commanded alpha [deg]"


def test_geometry_measurements_are_named_by_pose(tmp_path, figures):
    pose = np.array([[20.2, -30.0, 2.0], [0.0, -10.0, -1.0]])
    labels = pose_labels(pose, np.array([0.0, 4.0]))
    assert labels == ["x 20 y -30 a 2 th 0", "x 0 y -10 a -1 th 4"]
    draw_geometry_residuals(np.zeros((2, 3)), np.zeros((2, 3)), labels, tmp_path / "g.png")
    ticks = [t.get_text() for t in figures[0].axes[-1].get_xticklabels()]
    assert ticks == labels
