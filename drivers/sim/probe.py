"""Where the simulated model really is: for `--sim-truth` runs only (docs/log-format.md).

`true_pose_probe(driver)` is None for any driver but an in-process simulator
given a truth (`SimParams.truth`): the runner logs `/sim/true_pose` only then,
so a real driver's log never holds it.
"""

from __future__ import annotations

from collections.abc import Callable

from ..base import Driver

TruePose = Callable[[float], tuple[float, float, float]]
"""theta_deg (the sting tip mounted, nominal) -> (x_mm, y_mm, alpha_deg) in the model frame."""


def true_pose_probe(driver: Driver) -> TruePose | None:
    """The simulator's truth, read under the device's lock; None without a truth."""
    device = getattr(getattr(driver, "link", None), "device", None)
    model = getattr(device, "model", None)
    params = getattr(model, "params", None)
    if device is None or model is None or getattr(params, "truth", None) is None:
        return None

    def probe(theta_deg: float) -> tuple[float, float, float]:
        with device.lock:
            model.advance()
            pose: tuple[float, float, float] = model.true_pose(theta_deg)
            return pose

    return probe
