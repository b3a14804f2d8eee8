"""Command line: orchestrator run | validate | info | export-ssp | hil (and the others' commands)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import __version__
from .errors import OrchestratorError, OutputError, RobotError, ValidationError
from .resources import (ResourceError, copy_fmus, data_root, find_fmu, find_scenario, fmu_files, fmus_dir, is_installed,
                        native_library_path, scenario_names)

# Each command imports the modules it runs when it runs (the top layer: nothing imports cli): `orchestrator
# --help`, `info` or `fmus` do not load numpy, fmpy, dask, python-can or the robot builder.

DEBUG_HINT = "run again with --debug (or ORCHESTRATOR_DEBUG=1) for the Python traceback"
INTERNAL_ERROR_EXIT = 70


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: 'orchestrator: error: orchestrator run: argument --step: ...'."""

    def error(self, message):
        self.exit(2, f"orchestrator: error: {self.prog}: {message} (see '{self.prog} --help')\n")


def _common_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show the Python traceback of an unexpected error")
    return common


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="orchestrator", description="FMI co-simulation master (fmpy based)",
                     parents=[_common_options()])
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_commands(parser, commands, _common_options())
    return parser


SET_HELP = ("set a value (repeatable): INSTANCE.VARIABLE=VALUE (a parameter or start value) or any scenario key "
            "by its dotted TOML path, e.g. algorithm.step=0.001, recording.interval=0.01, "
            "can.route.master_encoders.drop=0.1")


def _add_commands(parser: argparse.ArgumentParser, commands, common: argparse.ArgumentParser) -> None:
    def add(name: str, **kwargs) -> argparse.ArgumentParser:
        return commands.add_parser(name, parents=[common], **kwargs)

    run = add("run", help="run a scenario (.toml) or an SSP archive (.ssp)")
    run.add_argument("scenario", type=Path)
    run.add_argument("--output", type=Path, help="results directory (default results/<scenario name>/)")
    run.add_argument("--stop-time", type=float, dest="stop_time")
    run.add_argument("--step", type=float)
    run.add_argument("--set", action="append", default=[], dest="overrides", metavar="PATH=VALUE", help=SET_HELP)
    run.add_argument("--slaves", type=int, metavar="N",
                     help="one master, N slaves: replicate the [fleet] instances (default: the scenario's fleet.slaves)")
    run.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    run.add_argument("--format", action="append", dest="formats", choices=("parquet", "hdf5", "mat"),
                     help="also write results.parquet / results.h5 / results.mat, the columns of results.csv "
                          "(repeatable; = recording.formats)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    loudness = run.add_mutually_exclusive_group()
    loudness.add_argument("-v", "--verbose", action="store_true",
                          help="also the FMUs' info messages on stderr (instantiated with logging on)")
    loudness.add_argument("-q", "--quiet", action="store_true",
                          help="no FMU messages and no progress bar on the console (fmu.log still has them)")
    run.add_argument("--no-native", action="store_true",
                     help="step in Python even where the native (C) stepping loop applies")
    run.add_argument("--checkpoint-every", type=float, dest="checkpoint_every", metavar="S",
                     help="write a checkpoint every S simulated seconds (= checkpoint.every)")
    run.add_argument("--checkpoint-wall-every", type=float, dest="checkpoint_wall_every", metavar="S",
                     help="write a checkpoint every S wall-clock seconds (= checkpoint.wall_every)")
    run.add_argument("--resume", action="store_true",
                     help="continue the interrupted run of the results directory from its last checkpoint")

    run.add_argument("--threads", type=int, metavar="N",
                     help="threads stepping the FMUs in the native loop (= algorithm.threads; default: the cores "
                          "available; 1: sequential)")

    resume = add("resume", help="continue an interrupted checkpointed run: `orchestrator resume RESULTS_DIR`")
    resume.add_argument("results", type=Path, help="the results directory of the interrupted run")
    resume.add_argument("--no-progress", action="store_true", help="no progress bar")
    resume.add_argument("-q", "--quiet", action="store_true", help="no FMU messages and no progress bar")

    validate = add("validate", help="check a scenario without running it")
    validate.add_argument("scenario", type=Path)
    validate.add_argument("--set", action="append", default=[], dest="overrides", metavar="PATH=VALUE", help=SET_HELP)
    validate.add_argument("--stop-time", type=float, dest="stop_time")
    validate.add_argument("--step", type=float)
    validate.add_argument("--slaves", type=int, metavar="N", help="one master, N slaves (as for run)")

    sweep = add("sweep", help="run every combination of a parameter grid on Dask")
    sweep.add_argument("scenario", type=Path)
    sweep.add_argument("--grid", action="append", default=[], metavar="INSTANCE.VARIABLE=A:B:N|X,Y,Z",
                       help="a swept parameter: N values from A to B inclusive, or a list (repeatable)")
    sweep.add_argument("--set", action="append", default=[], dest="overrides", metavar="INSTANCE.VARIABLE=VALUE",
                       help="a fixed parameter for every run (repeatable)")
    sweep.add_argument("--output", type=Path, help="sweep directory (default results/<scenario name>-sweep/)")
    sweep.add_argument("--stop-time", type=float, dest="stop_time")
    sweep.add_argument("--step", type=float)
    sweep.add_argument("--slaves", type=int, metavar="N", help="one master, N slaves (as for run)")
    sweep.add_argument("--workers", type=int, default=2, help="workers of the embedded local cluster (default 2)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="use this Dask scheduler instead (tcp://host:port)")
    sweep.add_argument("--heatmap", metavar="X[,Y]", help="swept parameters of the heat map (default: the first two)")
    sweep.add_argument("--no-run-csv", action="store_true", help="runs write summary.json only, no results.csv")
    sweep.add_argument("--plots", action="store_true", help="every run writes its PNG plots too")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.add_argument("--resume", action="store_true",
                       help="do not run again what the directory's sweep.csv has complete (same parameter values)")
    sweep.add_argument("--retries", type=int, default=2,
                       help="a run whose worker process died is run again on another worker this many times "
                            "(default 2), then it is failed")

    tune = add("tune", help="gain checks of the slave controllers (§7; rigid linearized loop)")
    tune.add_argument("scenario", type=Path)
    tune.add_argument("--set", action="append", default=[], dest="overrides", metavar="INSTANCE.VARIABLE=VALUE")
    tune.add_argument("--slaves", type=int, metavar="N", help="one master, N slaves (as for run)")
    tune.add_argument("--propose", action="store_true",
                      help="rigid controllers: propose stable gains (2), (4), (6) at the scenario's step (a robot "
                           "from a URDF: designed along its master's trajectory, as `robot build` does)")

    info = add("info", help="describe an FMU (a file or a built FMU's name); no FMU: the installation")

    hil = add("hil", help="run a scenario with a [can] bus as separate processes in real time")
    hil.add_argument("scenario", type=Path)
    hil.add_argument("--output", type=Path, help="results directory (default results/<scenario name>/)")
    hil.add_argument("--stop-time", type=float, dest="stop_time")
    hil.add_argument("--step", type=float, help="communication step = the real-time period (s)")
    hil.add_argument("--set", action="append", default=[], dest="overrides", metavar="INSTANCE.VARIABLE=VALUE")
    hil.add_argument("--peer-timeout", type=float, default=10.0, dest="peer_timeout",
                     help="s a node waits for the others at the start before giving up (default 10)")
    hil.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    hil.add_argument("--lockstep", action="store_true",
                     help="no wall clock: each point advances when every frame of it arrived (a step barrier on the "
                          "bus); results bit-identical to `orchestrator run` of the same scenario")
    hil.add_argument("--barrier-timeout", type=float, dest="barrier_timeout",
                     help="--lockstep: s to wait for a peer's step marker (default can.barrier_timeout, 5)")

    robot = add("robot", help="robots from a URDF: `robot build ROBOT.urdf --name Panda`")
    robot_commands = robot.add_subparsers(dest="robot_command", required=True)
    rbuild = robot_commands.add_parser("build", help="the three rigid FMUs and a scenario skeleton of a URDF chain")
    rbuild.add_argument("urdf", type=Path)
    rbuild.add_argument("--name", required=True, help="FMU name prefix, e.g. Panda -> PandaMasterRobot.fmu, ...")
    rbuild.add_argument("--joints", help="comma-separated moving joints (the others are locked at 0)")
    rbuild.add_argument("--tip", help="tip link of the chain (default: the last moving joint's child)")
    rbuild.add_argument("--fmi", type=int, choices=(2, 3), action="append", help="FMI version (default: both)")
    rbuild.add_argument("--step", type=float, default=0.0005, help="communication step for the gains (s)")
    rbuild.add_argument("--slave-mass-scale", type=float, default=1.15, dest="slave_mass_scale",
                        help="slave link masses and inertias = master's x this (default 1.15)")
    rbuild.add_argument("--flexible", action="store_true",
                        help="flexible-joint family: controller (17)-(24) (K, J, B from --flex-params)")
    rbuild.add_argument("--flex-params", type=Path, dest="flex_params",
                        help="TOML with K, J, B per joint (default: <urdf>.flex.toml next to the URDF)")
    rbuild.add_argument("--flex-gains", choices=("design", "paper"), default="design", dest="flex_gains",
                        help="--flexible: gains by root placement of lambda(s) along the trajectory (default) or the "
                             "§8 gains of the paper (checked and predicted alike)")
    rbuild.add_argument("--trajectory", choices=("joint", "cartesian"), default="joint",
                        help="master's q_d: joint harmonics (default) or a Cartesian tip path through the inverse "
                             "kinematics (rigid only)")
    for key, text in (("offset", "hold posture (offset of q_d)"), ("a1", "amplitudes of sin(w t)"),
                      ("a2", "amplitudes of sin(2 w t)"), ("a3", "amplitudes of sin(3 w t)")):
        rbuild.add_argument(f"--traj-{key}", dest=f"traj_{key}", metavar="X1,X2,...",
                            help=f"master's {text}, one value per joint (default: designed for the robot)")
    rbuild.add_argument("--traj-omega", type=float, dest="traj_omega", help="fundamental w of q_d [rad/s] "
                        "(default 2 pi 0.2)")
    rbuild.add_argument("--torque-fraction", type=float, default=0.5, dest="torque_fraction",
                        help="share of each joint's effort limit the trajectory's inverse dynamics may need "
                             "(default 0.5)")
    rbuild.add_argument("--dist", type=Path, help="FMU output folder (default fmus/dist)")
    rbuild.add_argument("--tables", type=Path, help="folder of the generated tables and C glue (default build/robots)")
    rbuild.add_argument("--scenario", type=Path, dest="skeleton",
                        help="scenario skeleton to write (default scenarios/<name>.toml)")
    rbuild.add_argument("--force", action="store_true", help="overwrite an existing scenario skeleton")
    rbuild.add_argument("--cflags", help="C flags of the FMU binaries (default: fmubuild's)")
    rbuild.add_argument("--ldflags", default="")
    targets = rbuild.add_mutually_exclusive_group()
    targets.add_argument("--platform", action="append", default=[], metavar="TUPLE=CC",
                         help="a binary for TUPLE (x86_64-linux, x86_64-windows, aarch64-linux) built with compiler "
                              "CC; repeatable (default: x86_64-linux with gcc and every platform whose cross "
                              "compiler is installed, as `make fmus`)")
    targets.add_argument("--host-only", action="store_true", dest="host_only",
                         help="only the x86_64-linux binary (the quick build)")
    rbuild.add_argument("--fmi3-scalar", action="store_true", dest="fmi3_scalar",
                        help="also the FMI 3 build with scalar variables into <dist>/fmi3-scalar")

    export = add("export-ssp", help="write a scenario as an SSP 1.0 archive")
    export.add_argument("scenario", type=Path)
    export.add_argument("output", type=Path)
    for command in (run, validate, tune):   # issue 14: SSP component sources stay inside the archive by default
        command.add_argument("--allow-outside-sources", action="store_true", dest="allow_outside_sources",
                             help="an .ssp may name FMU files outside itself (absolute or '../' sources)")
    _add_package_commands(parser, commands, info)


def load_any(path: Path, allow_outside_sources: bool = False):
    """A scenario from a .toml file or an .ssp archive (component sources confined unless allowed)."""
    if path.suffix.lower() == ".ssp":
        from .ssp import load_ssp
        return load_ssp(path, allow_outside_sources)
    from .scenario import load_scenario
    return load_scenario(path)


def option_overrides(args) -> list:
    """--stop-time, --step, --threads and every --set as Overrides, in that order (validated like the file)."""
    from .scenario import Override, parse_override
    overrides = []
    for option, key in (("stop_time", "algorithm.stop_time"), ("step", "algorithm.step"),
                        ("threads", "algorithm.threads")):
        value = getattr(args, option, None)
        if value is not None:
            overrides.append(Override(key, value, "--" + option.replace("_", "-"), show_key=False))
    if getattr(args, "formats", None):
        overrides.append(Override("recording.formats", list(args.formats), "--format", show_key=False))
    return overrides + [parse_override(text) for text in getattr(args, "overrides", [])]


def load_with_options(args):
    """The scenario of `args.scenario` with --slaves, --stop-time, --step and --set applied and checked."""
    from .scenario import apply_overrides
    scenario = load_any(args.scenario, getattr(args, "allow_outside_sources", False))
    if getattr(args, "slaves", None) is not None:
        from .fleet import check_slave_count
        scenario.fleet.slaves = check_slave_count(args.slaves, "--slaves", "N")
    return apply_overrides(scenario, option_overrides(args))


def _command_run(args) -> int:
    from .execution import run_scenario
    from .recorder import ProgressBar
    from .fmu import FmuMessages
    for option in ("checkpoint_every", "checkpoint_wall_every"):
        value = getattr(args, option, None)
        if value is not None and not (value > 0 and value < float("inf")):
            raise OutputError(f"--{option.replace('_', '-')}: must be a positive number of seconds, got {value}")
    scenario = load_with_options(args)
    progress = None if args.no_progress or args.quiet else ProgressBar()
    directory = args.output if args.output is not None else scenario.results_dir
    messages = FmuMessages(None if args.quiet else "info" if args.verbose else "warning")
    command = {key: (str(v) if isinstance(v, Path) else v) for key, v in vars(args).items()
               if key in RUN_OPTIONS}
    command["scenario"], command["output"] = str(Path(args.scenario).resolve()), str(Path(directory).resolve())
    result, _, summary = run_scenario(scenario, directory, [], progress, plots=False if args.no_plots else None,
                                      native=not args.no_native, messages=messages,
                                      checkpoint_every=args.checkpoint_every,
                                      checkpoint_wall_every=args.checkpoint_wall_every, resume=args.resume,
                                      command=command, handle_signals=True)
    if progress is not None:
        progress.close()
    resumed = summary.get("checkpoints", {}).get("resumed_from")
    if resumed is not None:
        for note in resumed.get("fell_back", []):
            print(f"orchestrator: warning: {note}; resumed from {resumed['file']}", file=sys.stderr)
        print(f"resumed from t={resumed['time']:.9g} s ({resumed['file']})")
    if summary.get("status") == "interrupted":
        print(f"orchestrator: {result.error}; resume with: orchestrator resume {directory}", file=sys.stderr)
        return getattr(result.error, "exit_code", 130)
    if not result.completed:
        kept = f"; results up to t={result.time_reached:.9g} s kept in {directory / summary['results_csv']}" \
            if summary.get("results_csv") else ""
        print(f"orchestrator: error: {result.error}{kept}", file=sys.stderr)
        return getattr(result.error, "exit_code", 1)
    if result.terminated:
        ended = result.terminated
        print(f"terminated: instance '{ended['instance']}' ended the simulation at t={ended['time']:.9g} s"
              + (f": {ended['message']}" if ended["message"] else ""))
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


# the options of `run` a checkpoint keeps, so that `orchestrator resume DIR` runs the same again
RUN_OPTIONS = ("stop_time", "step", "overrides", "slaves", "formats", "no_plots", "no_native", "verbose",
               "checkpoint_every", "checkpoint_wall_every", "allow_outside_sources")


def _command_resume(args) -> int:
    """`run` again with the options its checkpoint kept, resuming."""
    from .checkpoint import load_checkpoint
    from .errors import CheckpointError
    from .outputs import WORK_NAME
    work = Path(args.results) / WORK_NAME
    if not work.is_dir():
        raise CheckpointError(str(args.results), f"no interrupted checkpointed run there ({WORK_NAME} is missing)")
    state, _, _ = load_checkpoint(work)
    command = state.get("command") or {}
    if "scenario" not in command:
        raise CheckpointError(str(args.results), "the checkpoint does not say how the run was started")
    run = _parser().parse_args(["run", command["scenario"]])
    for key in RUN_OPTIONS:
        if key in command:
            setattr(run, key, command[key])
    run.output, run.resume = Path(args.results), True
    run.no_progress, run.quiet = args.no_progress, args.quiet
    return _command_run(run)


def _command_validate(args) -> int:
    from .execution import prepare
    scenario = load_with_options(args)
    try:
        system, recorded, settings = prepare(scenario, [])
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


def _command_sweep(args) -> int:
    """Run the grid; exit 0 when the sweep finished (failed runs are rows of the table, not errors)."""
    from .recorder import ProgressBar
    from .sweep import parse_grid, run_sweep
    axes = [parse_grid(text) for text in args.grid]
    if args.slaves is not None:
        from .fleet import check_slave_count
        check_slave_count(args.slaves, "--slaves", "N")
    progress = None if args.no_progress else ProgressBar(delay=0.0)
    heatmap = [h.strip() for h in args.heatmap.split(",")] if args.heatmap else None
    result = run_sweep(args.scenario, axes, args.output, args.overrides, workers=args.workers,
                       scheduler=args.scheduler, progress=progress, heatmap=heatmap, stop_time=args.stop_time,
                       step=args.step, slaves=args.slaves, write_csv=not args.no_run_csv, plots=args.plots,
                       resume=args.resume, retries=args.retries)
    if progress is not None:
        progress.close()
    counts = {}
    for row in result.rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    print(f"{len(result.rows)} runs: " + ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
          + (f" ({result.reused} complete in the previous sweep, {result.ran} run now)" if args.resume else ""))
    print(f"table:   {result.csv_path}")
    if result.heatmap_path is not None:
        print(f"heatmap: {result.heatmap_path}")
    return 0


def _command_tune(args) -> int:
    """Print the checks of every slave controller; exit status 1 if any loop is unstable."""
    from .tuning import FlexGains, tune_scenario
    scenario = load_with_options(args)
    tuned = tune_scenario(scenario, [], propose=args.propose)
    print("\n\n".join(t.format() for t in tuned))
    for t in tuned if args.propose else ():
        if isinstance(t.report.gains, FlexGains):
            if t.prediction is None:     # hand-written flexible controllers: no design to propose
                continue
            print(f"[{t.instance}] proposed: " + " ".join(
                [f"--set {t.instance}.k{i}={x:.6g}" for i, x in enumerate(t.report.gains.k)] +
                [f"--set {t.instance}.gamma{i + 1}={x:.6g}" for i, x in enumerate(t.report.gains.gamma)]))
        elif hasattr(t.report, "gains"):
            print(f"[{t.instance}] proposed: " + " ".join(
                f"--set {t.instance}.{k}[{i + 1}]={x:.6g}" for k in ("Kp", "Kd", "Lp1", "Lp2")
                for i, x in enumerate(getattr(t.report.gains, k)))
                + (f" --set {t.instance}.n_substeps={t.substeps}" if t.substeps else ""))
    unstable = [t.instance for t in tuned if not t.stable]
    if unstable:
        print(f"orchestrator: warning: unstable gains in {', '.join(unstable)} (see WARNING lines)", file=sys.stderr)
        return 1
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


def _command_hil(args) -> int:
    from .can.hil import run_hil
    scenario = load_with_options(args)      # --stop-time, --step, --set checked like the file
    directory = args.output if args.output is not None else scenario.results_dir
    summary = run_hil(scenario, directory, args.overrides, args.peer_timeout, plots=False if args.no_plots else None,
                      lockstep=args.lockstep, barrier_timeout=args.barrier_timeout)
    print(f"results: {directory / summary['results_csv']}" if summary["results_csv"] else f"results: {directory}")
    print(f"summary: {directory / 'summary.json'}")
    for joint in summary["metrics"].get("joints", []):
        if "max_abs_error" in joint:
            print(f"joint {joint['joint']}: max|e| = {joint['max_abs_error']:.4g}, "
                  f"RMS e last half = {joint['rms_error_last_half']:.4g}")
    for node in summary["hil"]["nodes"]:
        t = node["timing"]
        if "period_jitter" not in t:             # --lockstep: not paced
            continue
        jitter = t.get("period_jitter", {})
        print(f"node {node['node']} ({', '.join(node['instances'])}): period jitter p50 {jitter.get('p50_us', 0):.1f} us, "
              f"p99 {jitter.get('p99_us', 0):.1f} us, max {jitter.get('max_us', 0):.1f} us; "
              f"deadline misses {t.get('deadline_misses')} of {t.get('points')}"
              f" ({100 * t.get('missed_fraction', 0):.2f} %); SCHED_FIFO "
              f"{'granted' if t.get('realtime', {}).get('sched_fifo') else 'not granted'}, mlockall "
              f"{'granted' if t.get('realtime', {}).get('mlockall') else 'not granted'}")
    for route, latency in summary["hil"]["frame_latency"].items():
        print(f"route {route}: frame latency p50 {latency['p50_us']:.1f} us, p99 {latency['p99_us']:.1f} us "
              f"({latency['delivered']} frames delivered)")
    return 0


def _command_export(args) -> int:
    from .scenario import load_scenario
    from .ssp import export_ssp
    scenario = load_scenario(args.scenario)
    try:
        path = export_ssp(scenario, args.output)
    except OSError as e:
        from .outputs import os_error_reason
        raise OutputError(f"{args.output}: cannot write the SSP archive: {os_error_reason(e)}") from None
    print(f"SSP archive: {path}")
    return 0


def _platforms(texts: list[str], urdf) -> tuple[tuple[str, str], ...]:
    """--platform TUPLE=CC arguments (the tuples fmus/fmubuild.py knows)."""
    known = ("x86_64-linux", "x86_64-windows", "aarch64-linux")
    out = []
    for text in texts:
        platform, _, cc = text.partition("=")
        if platform not in known or not cc:
            raise RobotError(str(urdf), f"--platform '{text}': expected TUPLE=COMPILER with TUPLE one of {', '.join(known)}")
        out.append((platform, cc))
    return tuple(out)


def _robot_platforms(args) -> tuple[tuple[tuple[str, str], ...], str]:
    """--platform as given, else x86_64-linux alone (--host-only) or with every installed cross compiler; and the
    line saying which (for the default also the platforms left out)."""
    from .robot.build import CROSS_COMPILERS, HOST_PLATFORM, installed_platforms
    if args.platform:
        platforms = _platforms(args.platform, args.urdf)
    else:
        platforms = ((HOST_PLATFORM, "gcc"),) if args.host_only else installed_platforms()
    missing = [] if args.platform or args.host_only else \
        [f"{p} (no {cc})" for p, cc in CROSS_COMPILERS if p not in dict(platforms)]
    return platforms, (f"platforms: {', '.join(p for p, _ in platforms)}"
                       + (f"; not built: {', '.join(missing)}" if missing else ""))


def _command_robot(args) -> int:
    from .robot.build import DEFAULT_CFLAGS, BuildOptions, build_robot
    platforms, platforms_line = _robot_platforms(args)
    traj = {}
    for key in ("offset", "a1", "a2", "a3"):
        text = getattr(args, f"traj_{key}")
        if text is not None:
            try:
                traj[f"traj_{key}"] = [float(x) for x in text.split(",")]
            except ValueError:
                raise RobotError(str(args.urdf), f"--traj-{key} '{text}': comma-separated numbers") from None
    if args.traj_omega is not None:
        traj["traj_omega"] = args.traj_omega
    options = BuildOptions(name=args.name, traj=traj or None, torque_fraction=args.torque_fraction, joints=tuple(j.strip() for j in args.joints.split(",") if j.strip())
                           if args.joints else None, tip=args.tip, fmi=tuple(args.fmi or (2, 3)), step=args.step,
                           slave_mass_scale=args.slave_mass_scale, scenario=args.skeleton, force=args.force,
                           flexible=args.flexible, flex_params=args.flex_params, flex_gains=args.flex_gains,
                           trajectory=args.trajectory,
                           cflags=args.cflags or DEFAULT_CFLAGS, ldflags=args.ldflags,
                           platforms=platforms, fmi3_scalar=args.fmi3_scalar,
                           **({"dist": args.dist} if args.dist else {}),
                           **({"tables": args.tables} if args.tables else {}))
    result = build_robot(args.urdf, options)
    chain = result.chain
    print(f"{args.urdf}: {chain.n} joints {chain.base} -> {chain.tip}: {', '.join(j.name for j in chain.joints)}"
          + (f"; locked at 0: {', '.join(chain.locked)}" if chain.locked else ""))
    for path in result.fmus:
        print(f"fmu:      {path}")
    print(platforms_line)
    print(f"scenario: {result.scenario}" + ("" if result.scenario_written else " (exists, kept; --force rewrites)"))
    print(result.report(options.step))
    print(f"build time: {result.seconds:.1f} s")
    return 0


# ---------------------------------------------------------------- the installed package (issue 15)
# --version, `fmus`, `info` without an FMU, names of shipped scenarios and FMUs (orchestrator/resources.py).

def _add_package_commands(parser: argparse.ArgumentParser, commands, info: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version", version=f"orchestrator (robosync) {__version__}")
    info.add_argument("fmu", type=Path, nargs="?",
                      help="an .fmu file, or a built FMU's name (Flex1SlaveController, fmi3/Flex1SlaveController)")
    fmus = commands.add_parser("fmus", help="list the built FMUs, or copy them out with --out DIR")
    fmus.add_argument("--out", type=Path, metavar="DIR",
                      help="copy them into DIR/fmi2/, DIR/fmi3/, DIR/fmi3-scalar/ and DIR/fmi3-lsbus/")
    fmus.add_argument("--fmi", choices=("2", "3", "3-scalar", "3-lsbus"), action="append", dest="versions",
                      help="only this FMI build (repeatable; default all four; 3-lsbus: the FMI-LS-BUS FMUs)")


def _resolve_names(args) -> None:
    """A shipped scenario's or FMU's name in place of a path (`orchestrator run flex1`)."""
    if getattr(args, "scenario", None) is not None:
        args.scenario = find_scenario(args.scenario)
    if getattr(args, "fmu", None) is not None:
        args.fmu = find_fmu(args.fmu)


def _command_fmus(args) -> int:
    versions = tuple(f"fmi{v}" for v in (args.versions or ("2", "3", "3-scalar", "3-lsbus")))
    files = copy_fmus(args.out, versions) if args.out is not None else \
        [f for f in fmu_files() if f.parent.name in versions]
    if not files:
        raise ResourceError(f"no built FMUs in {fmus_dir()} (in a clone: `make fmus`)")
    for path in files:
        print(path)
    return 0


def _command_installation(args) -> int:
    native = native_library_path()
    print(f"robosync {__version__} ({'installed package' if is_installed() else 'repository'}: {data_root()})")
    print(f"scenarios: {', '.join(scenario_names()) or '(none)'}")
    print(f"FMUs: {len(fmu_files())} ({', '.join(sorted({f.stem for f in fmu_files()})) or 'none: make fmus'})")
    print(f"native stepping library: {native if native.is_file() else 'not built (stepping in Python)'}")
    return 0


def _command_info_or_installation(args) -> int:
    return _command_info(args) if args.fmu is not None else _command_installation(args)


COMMANDS = {"run": _command_run, "resume": _command_resume, "validate": _command_validate, "tune": _command_tune, "sweep": _command_sweep,
            "info": _command_info_or_installation, "export-ssp": _command_export, "hil": _command_hil,
            "fmus": _command_fmus, "robot": _command_robot}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    debug = args.debug or os.environ.get("ORCHESTRATOR_DEBUG", "") not in ("", "0")
    try:
        _resolve_names(args)
        return COMMANDS[args.command](args)
    except OrchestratorError as e:
        print(f"orchestrator: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("orchestrator: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:   # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except OSError as e:      # a file or directory the user named (output path, ...)
        if debug:
            raise
        where = f"{e.filename}: " if e.filename else ""
        print(f"orchestrator: error: {where}{e.strerror or e} ({DEBUG_HINT})", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001  (the top-level handler: a bug, never a traceback for the user)
        if debug:
            raise
        text = " ".join(str(e).split())[:300]
        print(f"orchestrator: error: internal error: {type(e).__name__}: {text} ({DEBUG_HINT})", file=sys.stderr)
        return INTERNAL_ERROR_EXIT


if __name__ == "__main__":
    sys.exit(main())
