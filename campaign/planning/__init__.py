"""Planning: a run matrix with its rig, the route of every leg, the plan, and how it is shown.

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "Approach": "approach",
    "Estimate": "estimate",
    "estimate_time": "estimate",
    "Inputs": "inputs",
    "open_inputs": "inputs",
    "open_inputs_or_exit": "inputs",
    "Order": "plan",
    "Plan": "plan",
    "PlannedPoint": "plan",
    "park_steps": "route",
    "plan_matrix": "plan",
    "plan_or_exit": "plan",
    "refusal_problems": "plan",
    "Leg": "route",
    "PointKey": "route",
    "Route": "route",
    "Stops": "route",
    "plan_route": "route",
    "plan_csv": "output",
    "plan_summary": "output",
    "plan_tables": "output",
    "draw_plan": "envelope",
    "PlannedPoints": "envelope_plot",
    "plot_envelope": "envelope_plot",
    "draw_fixed_parts": "envelope_plot",
    "PoseSolution": "poses",
    "solve_fk": "poses",
    "solve_ik": "poses",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.planning.approach import Approach
    from campaign.planning.envelope import draw_plan
    from campaign.planning.envelope_plot import PlannedPoints, draw_fixed_parts, plot_envelope
    from campaign.planning.estimate import Estimate, estimate_time
    from campaign.planning.inputs import Inputs, open_inputs, open_inputs_or_exit
    from campaign.planning.output import plan_csv, plan_summary, plan_tables
    from campaign.planning.plan import (
        Order,
        Plan,
        PlannedPoint,
        plan_matrix,
        plan_or_exit,
        refusal_problems,
    )
    from campaign.planning.poses import PoseSolution, solve_fk, solve_ik
    from campaign.planning.route import Leg, PointKey, Route, Stops, park_steps, plan_route
