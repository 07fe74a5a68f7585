"""Planning: a run matrix with its rig, the route of every leg, the plan, and how it is shown.

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.planning.approach import Approach as Approach
    from campaign.planning.check import Checked as Checked
    from campaign.planning.check import check_matrix as check_matrix
    from campaign.planning.envelope import draw_plan as draw_plan
    from campaign.planning.envelope import envelope_paths as envelope_paths
    from campaign.planning.envelope_plot import PlannedPoints as PlannedPoints
    from campaign.planning.envelope_plot import draw_fixed_parts as draw_fixed_parts
    from campaign.planning.envelope_plot import plot_envelope as plot_envelope
    from campaign.planning.estimate import Estimate as Estimate
    from campaign.planning.estimate import estimate_time as estimate_time
    from campaign.planning.inputs import Inputs as Inputs
    from campaign.planning.inputs import open_inputs as open_inputs
    from campaign.planning.inputs import open_inputs_or_exit as open_inputs_or_exit
    from campaign.planning.output import plan_csv as plan_csv
    from campaign.planning.output import plan_summary as plan_summary
    from campaign.planning.output import plan_tables as plan_tables
    from campaign.planning.plan import Order as Order
    from campaign.planning.plan import Plan as Plan
    from campaign.planning.plan import PlannedPoint as PlannedPoint
    from campaign.planning.plan import plan_matrix as plan_matrix
    from campaign.planning.plan import plan_or_exit as plan_or_exit
    from campaign.planning.plan import refusal_problems as refusal_problems
    from campaign.planning.plot_labels import label_places as label_places
    from campaign.planning.poses import PoseSolution as PoseSolution
    from campaign.planning.poses import solve_fk as solve_fk
    from campaign.planning.poses import solve_ik as solve_ik
    from campaign.planning.route import Leg as Leg
    from campaign.planning.route import PointKey as PointKey
    from campaign.planning.route import Route as Route
    from campaign.planning.route import Stops as Stops
    from campaign.planning.route import park_steps as park_steps
    from campaign.planning.route import plan_route as plan_route
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)
