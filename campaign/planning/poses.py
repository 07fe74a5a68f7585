"""One pose or one set of movers, solved against a rig, as a report for `cts ik` / `cts fk`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, TypedDict

from cts_core.kinematics import Movers, Movers3, Pose, nodes
from cts_core.rig import Rig, solve_movers, solve_pose
from cts_core.steps import StepTargets, achieved_pose, rounding_bound, to_steps

if TYPE_CHECKING:
    from cts_core.gate import Steps3  # an annotation: the gate (and numpy) is not for one pose


class PoseJson(TypedDict):
    """A pose in PoseSolutionJson: achieved, or the error rounding to steps makes."""

    x_mm: float
    y_mm: float
    alpha_deg: float


class MoverFieldsJson(TypedDict):
    """The movers as JSON fields: each one's displacement and the whole motor steps it is
    commanded (in a plan, a `cts ik` report, a plan's CSV row)."""

    dx_mm: float
    dyf_mm: float
    dym_mm: float
    dx_steps: int
    dyf_steps: int
    dym_steps: int


def mover_fields(movers_mm: Movers3, steps: Steps3) -> MoverFieldsJson:
    """The movers' displacements and motor steps as MoverFieldsJson (AXIS_NAMES' order)."""
    (dx, dyf, dym), (dx_steps, dyf_steps, dym_steps) = movers_mm, steps
    return {
        "dx_mm": float(dx),
        "dyf_mm": float(dyf),
        "dym_mm": float(dym),
        "dx_steps": int(dx_steps),
        "dyf_steps": int(dyf_steps),
        "dym_steps": int(dym_steps),
    }


class PoseSolutionJson(MoverFieldsJson):
    """What `PoseSolution.as_json` returns (and `cts ik` / `cts fk --json` print)."""

    rig: str
    x_mm: float
    y_mm: float
    alpha_deg: float
    theta_deg: float
    beta_deg: float
    mobile_rail_mm: float
    achieved: PoseJson
    rounding_error: PoseJson
    rounding_bound: dict[str, float]  # x_mm, y_mm, alpha_deg


@dataclass(frozen=True)
class PoseSolution:
    """A pose, its movers, the whole-step targets and what rounding to steps costs."""

    rig: str
    theta_deg: float
    pose: Pose
    movers: Movers
    steps: StepTargets
    achieved: Pose
    bound: tuple[float, float, float]
    mobile_rail_mm: float

    def as_json(self) -> PoseSolutionJson:
        p, m, s, a = self.pose, self.movers, self.steps, self.achieved
        return {
            "rig": self.rig,
            "x_mm": float(p.x_mm),
            "y_mm": float(p.y_mm),
            "alpha_deg": float(p.alpha_deg),
            "theta_deg": self.theta_deg,
            "beta_deg": float(p.beta_deg),
            **mover_fields(
                (float(m.dx_mm), float(m.dyf_mm), float(m.dym_mm)),
                (int(s.dx_steps), int(s.dyf_steps), int(s.dym_steps)),
            ),
            "mobile_rail_mm": self.mobile_rail_mm,
            "achieved": {
                "x_mm": float(a.x_mm),
                "y_mm": float(a.y_mm),
                "alpha_deg": float(a.alpha_deg),
            },
            "rounding_error": {
                "x_mm": float(a.x_mm - p.x_mm),
                "y_mm": float(a.y_mm - p.y_mm),
                "alpha_deg": float(a.alpha_deg - p.alpha_deg),
            },
            "rounding_bound": dict(zip(("x_mm", "y_mm", "alpha_deg"), self.bound, strict=True)),
        }


def _solution(rig: Rig, pose: Pose, movers: Movers, theta_deg: float) -> PoseSolution:
    steps = to_steps(movers, rig.steps_per_mm)
    achieved = achieved_pose(steps, rig.steps_per_mm, theta_deg, rig.geometry)
    bound = rounding_bound(movers, rig.steps_per_mm, theta_deg, rig.geometry)
    chain = nodes(movers.dx_mm, movers.dyf_mm, movers.dym_mm, theta_deg, rig.geometry)
    return PoseSolution(
        rig=rig.name,
        theta_deg=theta_deg,
        pose=pose,
        movers=movers,
        steps=steps,
        achieved=achieved,
        bound=(bound.x_mm, bound.y_mm, bound.alpha_deg),
        mobile_rail_mm=float(chain.mobile_rail_mm),
    )


def solve_ik(
    rig: Rig, x_mm: float, y_mm: float, alpha_deg: float, theta_deg: float
) -> PoseSolution:
    """Movers for a pose; raises cts_core.LimitError naming the limit."""
    movers, _ = solve_pose(rig, x_mm, y_mm, alpha_deg, theta_deg)
    pose = Pose(x_mm=x_mm, y_mm=y_mm, alpha_deg=alpha_deg, beta_deg=float(movers.beta_deg))
    return _solution(rig, pose, movers, theta_deg)


def solve_fk(
    rig: Rig, dx_mm: float, dyf_mm: float, dym_mm: float, theta_deg: float
) -> PoseSolution:
    """Pose for a set of movers; raises cts_core.LimitError naming the limit."""
    pose = solve_movers(rig, dx_mm, dyf_mm, dym_mm, theta_deg)
    movers = Movers(dx_mm=dx_mm, dyf_mm=dyf_mm, dym_mm=dym_mm, beta_deg=pose.beta_deg)
    return _solution(rig, pose, movers, theta_deg)
