"""A random geometry calibration problem (issue 21's target): a rig perturbed by up to 2 mm
and its sting tip by 0.2 deg, 40 random poses clear of the envelope read at 0.02 mm /
0.005 deg by an instrument in a tracker's frame or zeroed at rest, and the fit. Shared by
tests/test_measurement_truth.py and bench/calibration.py."""

from __future__ import annotations

import numpy as np

from campaign.calibration.geometry import clear_candidates
from cts_core.calibration import (
    GeometryFit,
    fit_geometry,
    frame_zeroed_at,
    measured_model,
    params_of,
    pose_model,
    to_frame,
)
from schemas.rig import load_rig

RIG = load_rig("ttp")
TRACKER = np.array([500.0, -200.0, 1.5])  # the issue's: 500 mm, -200 mm, 1.5 deg
SIGMA = np.array([0.02, 0.02, 0.005])


def random_fit(seed: int, zeroed_at_rest: bool) -> tuple[GeometryFit, np.ndarray, np.ndarray]:
    """(the fit, the true parameters, the instrument's frame) for one draw."""
    rng = np.random.default_rng(seed)
    p0 = params_of(RIG.geometry)
    truth = p0 + rng.uniform(-2.0, 2.0, 10)
    truth[9] = 0.2
    q, th = clear_candidates(RIG, 9, 3, 5.0)
    pick = rng.choice(len(q), 40, replace=False)
    q, th = q[pick], th[pick]
    if zeroed_at_rest:  # its origin at P_M with the movers at zero, its X along the model's
        frame = frame_zeroed_at(pose_model(truth, np.zeros((1, 3)), np.zeros(1))[0])
    else:
        frame = TRACKER
    # The noise in the model frame, turned with it: the two instruments see one world.
    noise = rng.normal(0.0, 1.0, (40, 3)) * SIGMA
    measured = to_frame(frame, pose_model(truth, q, th) + noise)
    return fit_geometry(p0, q, th, measured, frame=True), truth, frame


def workspace_difference(fit: GeometryFit, truth: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The fitted pose less the truth over the workspace clear of the envelope, (N, 3), in
    the instrument's frame (the movers' absolute zero is its offset's: only so do they
    compare)."""
    q, th = clear_candidates(RIG, 9, 5, 0.0)
    return measured_model(fit.physical, q, th) - to_frame(frame, pose_model(truth, q, th))
