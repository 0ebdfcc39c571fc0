"""``sb3-ocean plan``: waypoints a survey vessel can follow, from a forecast file and start positions.

The subcommand module exposes :func:`add_parser` (declares the options on the ``sb3-ocean`` sub-parsers)
and :func:`run` (runs it and returns the exit status). Usage errors are ValueErrors raised before any
long work; ``sb3-ocean`` prints them as one line on stderr with exit status 2. The work is in
:mod:`sb3_ocean.planning`; docs/plan.md describes it.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from sb3_ocean.cli import Subparsers, add_trust_pickles, check_output_file

HELP = "plan survey waypoints (GeoJSON, GPX, CSV) from a forecast file and start positions"
DESCRIPTION = """Plan where survey vessels sample over the 5-day window of a forecast, from the forecast only.

The plan runs a planner (or a trained model) over the forecast: one sample every 6 h at the given speed,
21 per vessel. Each waypoint carries its time and the expected analysis error (posterior std) once the
plan is assimilated. With --observations and --replan-every, the samples taken so far are assimilated
into the forecast and the rest of the window is planned from the --start positions (the vessels'
reported positions at the re-plan time). See docs/plan.md.

  sb3-ocean plan --forecast forecast.nc --start 125.0,17.0 --start 128.0,20.0,180 --out plan.geojson
  sb3-ocean plan --forecast forecast.nc --start 125.2,17.9 --speed 10kn --planner lawnmower --out plan.gpx
  sb3-ocean plan --forecast forecast.nc --start 125.4,18.3 --observations day1.csv --replan-every 24h \\
      --out day2.geojson --plot day2.png
"""

_DURATION = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*(h|d)?\s*$", re.IGNORECASE)


def parse_duration(text: str) -> float:
    """``"24h"``, ``"1d"`` or a number of hours -> hours.

    :raises ValueError: naming the accepted forms
    """
    match = _DURATION.match(str(text))
    if match is None:
        raise ValueError(f"--replan-every must be hours or days such as 24h or 1d, got {text!r}")
    value = float(match.group(1))
    return value * 24.0 if (match.group(2) or "h").lower() == "d" else value


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Declare ``plan`` and its options on the ``sb3-ocean`` sub-parsers.

    :param subparsers: the object ``ArgumentParser.add_subparsers`` returned
    :return: the ``plan`` parser
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "plan", help=HELP, description=DESCRIPTION
    )
    source = parser.add_argument_group("forecast")
    source.add_argument(
        "--forecast",
        required=True,
        metavar="FILE",
        help="forecast netCDF file (OISST, GHRSST, CMEMS, ROMS, HYCOM, NEMO shapes, a scenario file)",
    )
    source.add_argument("--variable", default=None, help="SST variable of --forecast (default: searched)")
    source.add_argument(
        "--box",
        nargs=4,
        type=float,
        default=None,
        metavar=("LON_MIN", "LON_MAX", "LAT_MIN", "LAT_MAX"),
        help="planning box, cell edges in degrees (default: the file's extent)",
    )
    source.add_argument(
        "--resolution", type=float, default=None, help="planning cell size, degrees (default: the file's)"
    )
    source.add_argument(
        "--ensemble",
        default=None,
        metavar="FILE",
        help="ensemble forecast netCDF (a member dimension): B becomes the members' localized covariance, "
        "for the expected posterior std and for the variance planners",
    )
    source.add_argument(
        "--window-start",
        default=None,
        metavar="TIME",
        help="start of the 5-day window, ISO 8601 (default: the forecast's first time)",
    )
    vessels = parser.add_argument_group("vessels")
    vessels.add_argument(
        "--start",
        action="append",
        required=True,
        metavar="LON,LAT[,HEADING]",
        help="a vessel's position (degrees) and optional compass heading (degrees clockwise "
        "from north; default towards the box centre); repeat once per vessel",
    )
    vessels.add_argument(
        "--speed",
        default=None,
        help="vessel speed with its unit: 10kn, 18km/h, 2.5m/s (default: the paper's 5 cells "
        "per 6 h on its 1/10-degree grid, about 5.0 kn)",
    )
    policy = parser.add_argument_group("policy (one of)")
    policy.add_argument(
        "--planner",
        default=None,
        metavar="NAME",
        help="random, lawnmower, greedy_eta, greedy_variance or genetic (default greedy_variance)",
    )
    policy.add_argument(
        "--model",
        default=None,
        metavar="ALGO:PATH",
        help="a trained model, e.g. d3rqn:runs/best_model.zip (trained for this vessel count)",
    )
    parser.add_argument(
        "--weights-only",
        action="store_true",
        help="the default (kept for older command lines): --model is loaded without unpickling anything "
        "(its plain JSON and policy.pth as weights only)",
    )
    add_trust_pickles(parser, "load --model with SB3's load instead, which unpickles it")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random and genetic planners")
    replanning = parser.add_argument_group("re-planning")
    replanning.add_argument(
        "--observations",
        default=None,
        metavar="FILE",
        help="CSV of the samples taken so far: time (ISO 8601 or hours since the window "
        "start), lon, lat, value (degC), optional vessel",
    )
    replanning.add_argument(
        "--replan-every",
        default=None,
        metavar="DURATION",
        help="re-planning interval, e.g. 24h: the plan restarts at the first multiple "
        "after the last observation, from the --start positions",
    )
    output = parser.add_argument_group("output")
    output.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="waypoints; the suffix picks the format: .geojson/.json, .gpx or .csv",
    )
    output.add_argument("--plot", default=None, metavar="PNG", help="figure of the plan over the forecast")
    output.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bars on stderr (shown only for a stage that runs past 2 s)",
    )
    output.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out or --plot file that sb3-ocean plan did not write (an input "
        "file is never replaced)",
    )
    return parser


def _check(args: argparse.Namespace) -> None:
    """Every check that needs no reading of the forecast, so a bad command line fails at once."""
    from sb3_ocean.planning import check_policy, output_format, require_library
    from sb3_ocean.planning.waypoints import written_by_plan
    from sb3_ocean.registry import ALGORITHMS

    if args.out is None and args.plot is None:
        raise ValueError("nothing to write: give --out FILE and/or --plot PNG")
    if args.out is not None:
        require_library(output_format(args.out))
    if args.plot is not None and Path(args.plot).suffix.lower() != ".png":
        raise ValueError(f"--plot must be a .png file, got {args.plot}")
    inputs = [
        ("--forecast", args.forecast),
        ("--observations", args.observations),
        ("--ensemble", args.ensemble),
        ("--model", None if args.model is None else args.model.partition(":")[2] or None),
    ]
    for flag, name in inputs[:3]:
        if name is not None and Path(name).is_dir():
            raise ValueError(f"{flag}: {name} is a directory, not a file")
        if name is not None and not Path(name).is_file():
            raise ValueError(f"{flag}: file {name} does not exist")
    for flag, name in (("--out", args.out), ("--plot", args.plot)):
        if name is not None:
            if not Path(name).resolve().parent.is_dir():
                raise ValueError(f"{flag}: folder {str(Path(name).parent)!r} does not exist")
            check_output_file(flag, name, inputs=inputs, force=args.force, ours=written_by_plan)
    if (args.observations is None) != (args.replan_every is None):
        raise ValueError("--observations and --replan-every go together: re-planning needs both")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.weights_only and args.trust_pickles:
        raise ValueError("--weights-only (the default) and --trust-pickles exclude each other")
    if args.model is not None:
        if args.planner is not None:
            raise ValueError("give --planner NAME or --model ALGO:PATH, not both")
        algo, _, path = args.model.partition(":")
        if algo.lower() not in ALGORITHMS or not path:
            raise ValueError(
                f"--model must be ALGO:PATH with ALGO one of {', '.join(ALGORITHMS)}, got {args.model!r}"
            )
        if Path(path).is_dir():
            raise ValueError(f"--model: {path} is a directory, not a model zip")
        if not Path(path).is_file():
            raise ValueError(f"--model: file {path} does not exist")
    else:
        check_policy(args.planner, None)


def run(args: argparse.Namespace) -> int:
    """Read the forecast, plan (or re-plan), write the waypoints and the figure.

    :param args: the parsed ``plan`` options
    :return: exit status 0 (errors are raised as ValueError)
    """
    from sb3_ocean.evaluation.scenarios import progress_bar
    from sb3_ocean.planning import (
        VesselStart,
        ensemble_assimilation,
        load_forecast,
        load_members,
        make_plan,
        parse_speed,
        planning_scenario,
        plot_plan,
        read_observations,
        replan,
        replan_frame,
        write_plan,
    )

    _check(args)
    starts = [VesselStart.parse(text) for text in args.start]
    speed = None if args.speed is None else parse_speed(args.speed)
    every = None if args.replan_every is None else parse_duration(args.replan_every)
    progress = not args.no_progress
    n_files = 1 + sum(name is not None for name in (args.model, args.ensemble, args.observations))
    model = ensemble = observations = None
    # Reading the inputs has a bar of its own (loading a model imports torch), then planning has one.
    with progress_bar(n_files, "plan: reading", "file", progress) as bar:
        forecast, start_time = load_forecast(
            args.forecast,
            variable=args.variable,
            box=None if args.box is None else tuple(args.box),
            resolution=args.resolution,
            window_start=args.window_start,
        )
        bar.update(1)
        if args.model is not None:
            from sb3_ocean.experiments.grid import load_model

            algo, _, path = args.model.partition(":")
            model = load_model(algo.lower(), path, weights_only=not args.trust_pickles)
            bar.update(1)
        if args.ensemble is not None:
            ensemble = load_members(args.ensemble, forecast, start_time, args.variable)
            bar.update(1)
        if args.observations is not None:
            observations = read_observations(args.observations, forecast, start_time, n_vessels=len(starts))
            bar.update(1)
    options = {
        "ensemble": ensemble,
        "assimilation": None if ensemble is None else ensemble_assimilation(forecast),
        "planner": args.planner,
        "model": model,
        "speed_kmh": speed,
        "seed": args.seed,
        "start_time": start_time,
    }
    if observations is not None and every is not None:
        frame = replan_frame(observations, every, forecast.n_frames)
        plan = replan(forecast, observations, starts, frame=frame, progress=progress, **options)
    else:
        plan = make_plan(forecast, starts, progress=progress, **options)
    if args.out is not None:
        write_plan(plan, args.out)
    if args.plot is not None:
        plot_plan(plan, planning_scenario(forecast, args.seed), args.plot)
    times = plan.times()
    std = plan.posterior_std
    written = " and ".join(str(p) for p in (args.out, args.plot) if p is not None)
    print(
        f"wrote {written}: {plan.n_vessels} vessel(s) x {plan.samples.size // plan.n_vessels} samples "
        f"({plan.policy}), {str(times.min())[:16]} .. {str(times.max())[:16]} UTC, "
        f"{plan.speed_kmh:.2f} km/h = {plan.speed_cells:.2f} cells per 6 h; expected posterior std "
        f"{std.min():.3f}..{std.max():.3f} K (prior {plan.prior_std:.3f} K)",
        file=sys.stdout,
    )
    return 0
