"""Planning at sea, the library behind ``sb3-ocean plan``: from a forecast to a plan a vessel can follow
(waypoints in lon/lat and time), and daily re-planning.

A plan is the survey a policy (a classical planner or a trained model) would run over the forecast
alone. Nothing else is known at sea, so the planning scenario holds the forecast twice: as the
background and, in the truth slot the survey env requires, the forecast itself on the six-hourly
sampling frames (:func:`planning_scenario`). The innovation a vessel "sees" while planning is therefore
0, its expectation before sampling, and the sensor noise is switched off. Planners that read the truth
(:data:`~sb3_ocean.planners.TRUTH_AWARE_PLANNERS`, the oracle) are refused.

Each planned sample carries its expected posterior standard deviation: the analysis error the survey
would leave at that place and time once every planned sample (and, when re-planning, every sample
already taken) is assimilated under the assimilation's B. It depends on positions only, not on values.

Kinematics are the env's (eq. 1): one sample every 6 h, a move of ``speed_cells`` cells along one of 24
headings on a 15-degree lattice, turns of at most 45 degrees per step. A speed in knots or km/h is
converted with the grid's largest cell side (:func:`speed_cells`), so no leg asks more than that speed of
the vessel; on cells that are not square in km, legs along the shorter side are correspondingly shorter.

Re-planning (:func:`replan`) assimilates the samples taken so far into the forecast by optimal
interpolation (:mod:`sb3_ocean.assimilation`) and plans the rest of the window from each vessel's
reported position over the analysis.

The public names are imported from this package (``from sb3_ocean.planning import make_plan``); the
code is in four modules:

- :mod:`~sb3_ocean.planning.vessels`: speeds (:func:`parse_speed`, :func:`speed_cells`) and starts
  (:class:`VesselStart`, :func:`start_cells`, :func:`grid_longitude`);
- :mod:`~sb3_ocean.planning.plan`: the planning scenario, forecast and ensemble reading, the
  survey a policy runs, :class:`Plan`, :class:`PlanOptions` and :func:`make_plan`;
- :mod:`~sb3_ocean.planning.replan`: observations (:func:`read_observations`) and
  :func:`replan`;
- :mod:`~sb3_ocean.planning.waypoints`: the plan written as GeoJSON, GPX or CSV waypoints
  (:func:`write_plan`) and drawn over the forecast (:func:`plot_plan`).
"""

from sb3_ocean.planning.plan import (
    DEFAULT_PLANNER,
    SURVEY_STEPS,
    Plan,
    PlanOptions,
    as_time,
    check_policy,
    default_assimilation,
    ensemble_assimilation,
    load_forecast,
    load_members,
    make_plan,
    plan_progress,
    planning_scenario,
    posterior_std,
    run_survey,
    survey_config,
)
from sb3_ocean.planning.replan import (
    observation_samples,
    read_observations,
    remaining_scenario,
    replan,
    replan_frame,
)
from sb3_ocean.planning.vessels import (
    PAPER_SPEED_CELLS,
    SPEED_UNITS,
    STEP_H,
    VesselStart,
    cell_size_km,
    grid_longitude,
    paper_speed_kmh,
    parse_speed,
    speed_cells,
    start_cells,
)
from sb3_ocean.planning.waypoints import (
    FORMATS,
    output_format,
    plan_text,
    plot_plan,
    require_library,
    to_csv,
    to_geojson,
    to_gpx,
    write_plan,
)

__all__ = [
    "DEFAULT_PLANNER",
    "FORMATS",
    "PAPER_SPEED_CELLS",
    "SPEED_UNITS",
    "STEP_H",
    "SURVEY_STEPS",
    "Plan",
    "PlanOptions",
    "VesselStart",
    "as_time",
    "cell_size_km",
    "check_policy",
    "default_assimilation",
    "ensemble_assimilation",
    "grid_longitude",
    "load_forecast",
    "load_members",
    "make_plan",
    "observation_samples",
    "output_format",
    "paper_speed_kmh",
    "parse_speed",
    "plan_progress",
    "plan_text",
    "planning_scenario",
    "plot_plan",
    "posterior_std",
    "read_observations",
    "remaining_scenario",
    "replan",
    "replan_frame",
    "require_library",
    "run_survey",
    "speed_cells",
    "start_cells",
    "survey_config",
    "to_csv",
    "to_geojson",
    "to_gpx",
    "write_plan",
]
