"""Run the fuzz harnesses for a bounded time and report executions, coverage and findings.

    python -m fuzz.run all|fmi2|fmi3|lsbus|can|scenario [--seconds N]      (default N: $FUZZ_TIME or 600)

Each harness starts from its seed corpus fuzz/corpus/<name>/ (read only) plus a working corpus
build/fuzz/corpus/<name>/ (kept between runs); a crash, leak, timeout (one input over 25 s) or out-of-memory
(2.5 GB) stops it with a non-zero status and writes the input to build/fuzz/artifacts/. `make fuzz` builds the C
harnesses and the instrumented FMUs first; tests/fuzz/test_fuzz.py runs each for a few tens of seconds."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "build" / "fuzz"
ASAN = {"ASAN_OPTIONS": "verify_asan_link_order=0:detect_leaks=1:allocator_may_return_null=1",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


@dataclasses.dataclass(frozen=True)
class Harness:
    name: str
    command: tuple[str, ...]
    env: dict

    @property
    def seeds(self) -> Path:
        return ROOT / "fuzz" / "corpus" / self.name


HARNESSES = {
    "fmi2": Harness("fmi2", (str(BUILD / "fmi2_fuzz"),), {**ASAN, "FUZZ_FMU_DIR": str(BUILD / "fmi2")}),
    "fmi3": Harness("fmi3", (str(BUILD / "fmi3_fuzz"),), {**ASAN, "FUZZ_FMU_DIR": str(BUILD / "fmi3")}),
    "lsbus": Harness("lsbus", (str(BUILD / "lsbus_fuzz"),), ASAN),
    "can": Harness("can", (sys.executable, "-m", "fuzz.can_fuzz"), {}),
    "scenario": Harness("scenario", (sys.executable, "-m", "fuzz.scenario_fuzz"), {}),
}


@dataclasses.dataclass
class Outcome:
    name: str
    seconds: int
    returncode: int
    executions: int
    coverage: int          # libFuzzer "cov": instrumented edges reached
    features: int
    corpus: int
    finding: str           # first error line, "" when clean
    log_tail: str
    seeds_done: bool = False   # libFuzzer's INITED: every seed input ran before the mutations

    @property
    def clean(self) -> bool:
        return self.returncode == 0 and not self.finding and self.executions > 0


def run(name: str, seconds: int, work: Path | None = None) -> Outcome:
    harness = HARNESSES[name]
    work = work or BUILD / "corpus" / name
    artifacts = BUILD / "artifacts"
    work.mkdir(parents=True, exist_ok=True)
    artifacts.mkdir(parents=True, exist_ok=True)
    if not Path(harness.command[0]).exists() and harness.command[0] != sys.executable:
        raise SystemExit(f"{harness.command[0]} is missing: run `make fuzz`")
    command = [*harness.command, str(work), str(harness.seeds), f"-max_total_time={seconds}", "-timeout=25",
               "-rss_limit_mb=2560", "-print_final_stats=1", f"-artifact_prefix={artifacts}/{name}-"]
    proc = subprocess.run(command, cwd=ROOT, env={**os.environ, **harness.env}, capture_output=True, text=True,
                          timeout=seconds + 600)
    log = proc.stdout + proc.stderr
    done = re.findall(r"#(\d+)\s+DONE\s+cov: (\d+) ft: (\d+) corp: (\d+)", log)
    runs = re.findall(r"Done (\d+) runs", log)
    last = re.findall(r"#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)", log)
    execs, cov, ft, corp = (int(x) for x in (done[-1] if done else last[-1] if last else (0, 0, 0, 0)))
    if runs:
        execs = int(runs[-1])
    errors = [line for line in log.splitlines()
              if re.search(r"ERROR: |runtime error:|Uncaught Python exception|SUMMARY: ", line)]
    return Outcome(name, seconds, proc.returncode, execs, cov, ft, corp, errors[0] if errors else "", log[-4000:],
                   bool(re.search(r"#\d+\s+INITED", log)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fuzz.run", description=__doc__.splitlines()[0])
    parser.add_argument("harness", choices=[*HARNESSES, "all"])
    parser.add_argument("--seconds", type=int, default=int(os.environ.get("FUZZ_TIME", "600")))
    args = parser.parse_args(argv)
    names = list(HARNESSES) if args.harness == "all" else [args.harness]
    status = 0
    for name in names:
        outcome = run(name, args.seconds)
        print(json.dumps({k: v for k, v in dataclasses.asdict(outcome).items() if k != "log_tail"}), flush=True)
        if not outcome.clean:
            print(outcome.log_tail, file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
