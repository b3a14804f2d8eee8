"""Command line: orchestrator run | validate | info | export-ssp."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import OrchestratorError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="orchestrator", description="FMI co-simulation master (fmpy based)")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run a scenario (.toml) or an SSP archive (.ssp)")
    run.add_argument("scenario", type=Path)
    run.add_argument("--output", type=Path, help="results directory (default results/<scenario name>/)")
    run.add_argument("--stop-time", type=float, dest="stop_time")
    run.add_argument("--step", type=float)
    run.add_argument("--set", action="append", default=[], dest="overrides", metavar="INSTANCE.VARIABLE=VALUE",
                     help="override a parameter or start value (repeatable)")
    run.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")

    validate = commands.add_parser("validate", help="check a scenario without running it")
    validate.add_argument("scenario", type=Path)
    validate.add_argument("--set", action="append", default=[], dest="overrides", metavar="INSTANCE.VARIABLE=VALUE")

    info = commands.add_parser("info", help="describe an FMU")
    info.add_argument("fmu", type=Path)

    export = commands.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive")
    export.add_argument("scenario", type=Path)
    export.add_argument("output", type=Path)
    return parser


def load_any(path: Path):
    """A scenario from a .toml file or an .ssp archive."""
    if path.suffix.lower() == ".ssp":
        from .ssp import load_ssp
        return load_ssp(path)
    from .scenario import load_scenario
    return load_scenario(path)


def _command_run(args) -> int:
    from .execution import run_scenario
    from .recorder import ProgressBar
    scenario = load_any(args.scenario)
    if args.stop_time is not None:
        scenario.stop_time = args.stop_time
    if args.step is not None:
        scenario.step = args.step
    progress = None if args.no_progress else ProgressBar()
    directory = args.output if args.output is not None else scenario.results_dir
    result, _, summary = run_scenario(scenario, directory, args.overrides, progress,
                                      plots=False if args.no_plots else None)
    if progress is not None:
        progress.close()
    if not result.completed:
        kept = f"; results up to t={result.time_reached:.9g} s kept in {directory / summary['results_csv']}" \
            if summary.get("results_csv") else ""
        print(f"orchestrator: error: {result.error}{kept}", file=sys.stderr)
        return getattr(result.error, "exit_code", 1)
    print(f"results: {directory / summary['results_csv']}" if summary["results_csv"] else f"results: {directory}")
    print(f"summary: {directory / 'summary.json'}")
    for name in summary.get("plots", []):
        print(f"plot:    {directory / name}")
    for joint in summary["metrics"].get("joints", []):
        if "max_abs_error" in joint:
            print(f"joint {joint['joint']}: max|e| = {joint['max_abs_error']:.4g}, "
                  f"max|e| last half = {joint['max_abs_error_last_half']:.4g}, "
                  f"RMS e last half = {joint['rms_error_last_half']:.4g}")
    print(f"wall time: {summary['wall_time']:.2f} s ({summary['wall_time_per_step_us']:.1f} us per step)")
    return 0


def _command_validate(args) -> int:
    from .errors import ValidationError
    from .execution import prepare
    scenario = load_any(args.scenario)
    try:
        system, recorded, settings = prepare(scenario, args.overrides)
    except ValidationError as e:
        if len(e.problems) < 2:
            raise
        print(f"orchestrator: error: {args.scenario}: {len(e.problems)} problems", file=sys.stderr)
        for problem in e.problems:
            print(f"  {problem}", file=sys.stderr)
        return e.exit_code
    print(f"{args.scenario}: OK ({len(system.instances)} instances, {len(system.connections)} connections, "
          f"{settings.algorithm}, step {settings.step:g} s, stop {settings.stop_time:g} s)")
    return 0


def _command_info(args) -> int:
    from .fmu import read_description
    d = read_description(args.fmu)
    print(f"{d.model_identifier}  FMI {d.fmi_version_text}  guid {d.guid}")
    if d.default_step:
        print(f"default step: {d.default_step:g} s")
    for causality in ("input", "output", "parameter", "structuralParameter", "independent"):
        variables = d.with_causality(causality)
        if not variables:
            continue
        print(f"{causality}s:")
        for v in variables:
            unit = f" [{v.unit}]" if v.unit else ""
            start = f" = {v.start}" if v.start is not None else ""
            through = ""
            if causality == "output" and d.feedthrough.get(v.name):
                through = "  (direct feedthrough from " + ", ".join(sorted(d.feedthrough[v.name])) + ")"
            print(f"  {v.name}: {v.kind}{unit}{start}{through}  {v.description}")
    return 0


def _command_export(args) -> int:
    from .scenario import load_scenario
    from .ssp import export_ssp
    path = export_ssp(load_scenario(args.scenario), args.output)
    print(f"SSP archive: {path}")
    return 0


COMMANDS = {"run": _command_run, "validate": _command_validate, "info": _command_info,
            "export-ssp": _command_export}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except OrchestratorError as e:
        print(f"orchestrator: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("orchestrator: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
