"""The envelope picture renders, and the reachable region matches the kinematics."""

import numpy as np

from campaign.planning.envelope_plot import PlannedPoints, plot_envelope, reachable_mask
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
