"""The envelope picture renders, and the reachable region matches the kinematics."""

import numpy as np

from campaign.planning.envelope_plot import (
    PlannedPoints,
    plot_envelope,
    reachable_mask,
    zoom_extent,
)
from cts_core import check_movers, forward
from schemas.rig import load_rig

RIG = load_rig("ttp")


def test_reachable_mask_agrees_with_forward_kinematics():
    rng = np.random.default_rng(2)
    n = 400
    dx = rng.uniform(0, 300, n)
    dyf = rng.uniform(-100, 100, n)
    dym = dyf + rng.uniform(-120, 120, n)
    ok = np.array([r is None for r in check_movers(RIG.workspace, dx, dyf, dym, 0.0)])
    p = forward(dx[ok], dyf[ok], dym[ok], 0.0)
    for x, y in zip(np.asarray(p.x_mm)[:50], np.asarray(p.y_mm)[:50], strict=True):
        assert reachable_mask(RIG, 0.0, np.array([x]), np.array([y]), n_beta=721)[0, 0]
    # Far outside every stroke: not reachable.
    assert not reachable_mask(RIG, 0.0, np.array([900.0]), np.array([0.0]))[0, 0]


def test_plot_writes_a_png(tmp_path):
    q = np.array([[10.0, -10.0, -10.0], [40.0, -30.0, -35.0], [60.0, 40.0, 40.0]])
    plan = PlannedPoints(
        movers_mm=q,
        theta_deg=0.0,
        min_clearance_mm=np.array([12.0, 30.0, -1.0]),
        refused=np.array([False, False, True]),
        home_mm=np.zeros(3),
        labels=["a", "b", "c"],
    )
    out = plot_envelope(RIG, plan, tmp_path / "env.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000


def test_the_zoomed_panel_holds_every_point_with_a_margin():
    from cts_core.scene import scene_for

    q = np.array([[10.0, -10.0, -10.0], [40.0, -30.0, -35.0], [12.0, -12.0, -11.0]])
    plan = PlannedPoints(q, 0.0, np.zeros(3), np.zeros(3, dtype=bool))
    (x0, x1), (y0, y1) = zoom_extent(scene_for(RIG), plan, q)
    p = forward(q[:, 0], q[:, 1], q[:, 2], 0.0)
    x, y = np.asarray(p.x_mm), np.asarray(p.y_mm)
    assert x0 < x.min() and x.max() < x1 and y0 < y.min() and y.max() < y1
    # A tenth of the span at least on each side, and never narrower than 40 mm.
    assert min(x.min() - x0, x1 - x.max()) >= 0.1 * (x.max() - x.min())
    assert x1 - x0 >= 40 and (x1 - x0) < 0.2 * 1100  # far tighter than the section
    one = zoom_extent(scene_for(RIG), plan, q[:1])
    assert one[0][1] - one[0][0] == 40 and one[1][1] - one[1][0] == 30
