"""atheris harness: the scenario loader (TOML text -> Scenario) on arbitrary bytes.

An input starting with byte 0 is structured: a shipped scenario (scenarios/*.toml) with values replaced by
fuzzed ones of any TOML type (NaN, inf, huge integers, long or climbing strings, nesting); otherwise it is TOML
text: tomllib parses it; orchestrator.scenario.parse_scenario checks the schema. Refusals are
tomllib.TOMLDecodeError and the orchestrator's typed errors (OrchestratorError: ScenarioError ...); any other
exception (TypeError, KeyError, OverflowError ...), a crash or a hang is a finding. No FMU is read.
    python -m fuzz.scenario_fuzz [libFuzzer options] [corpus dirs]"""
import sys
import tomllib
from pathlib import Path

import atheris

# The loader and the TOML parser are instrumented; numpy, asyncio and the rest of what importing
# orchestrator.scenario pulls in are not (instrumenting them cost tens of seconds per run and guided nothing).
with atheris.instrument_imports(include=["orchestrator", "tomllib"]):
    from orchestrator.errors import OrchestratorError
    from orchestrator.scenario import parse_scenario

FILE = Path("fuzz-scenario.toml")
SEEDS = [tomllib.loads(p.read_text()) for p in sorted((Path(__file__).resolve().parents[1] / "scenarios").glob("*.toml"))]


def fuzzed_value(fdp: atheris.FuzzedDataProvider, depth: int = 0):
    kind = fdp.ConsumeIntInRange(0, 8)
    if kind == 0:
        return fdp.ConsumeInt(9)                       # beyond 64 bits too
    if kind == 1:
        return fdp.ConsumeRegularFloat() if fdp.ConsumeBool() else fdp.PickValueInList(
            [float("nan"), float("inf"), -float("inf"), 0.0, -0.0, 1e300, 5e-324])
    if kind == 2:
        return fdp.ConsumeUnicodeNoSurrogates(fdp.ConsumeIntInRange(0, 40))
    if kind == 3:
        return fdp.ConsumeBool()
    if kind in (4, 5) and depth < 4:
        return [fuzzed_value(fdp, depth + 1) for _ in range(fdp.ConsumeIntInRange(0, 4))]
    if kind in (6, 7) and depth < 4:
        return {fdp.ConsumeUnicodeNoSurrogates(8): fuzzed_value(fdp, depth + 1) for _ in range(fdp.ConsumeIntInRange(0, 4))}
    return fdp.PickValueInList(["results/x", "..", ".", "/abs", "a" * 300, "flex1", "master.q", "jacobi", ""])


def mutated_seed(data: bytes) -> dict:
    """A shipped scenario with a few values replaced (keys chosen along existing paths, or new keys)."""
    fdp = atheris.FuzzedDataProvider(data)
    import copy
    table = copy.deepcopy(fdp.PickValueInList(SEEDS))
    for _ in range(fdp.ConsumeIntInRange(1, 4)):
        node = table
        while isinstance(node, (dict, list)) and node and fdp.ConsumeBool():
            key = fdp.PickValueInList(list(node.keys()) if isinstance(node, dict) else list(range(len(node))))
            if not isinstance(node[key], (dict, list)):
                break
            node = node[key]
        if isinstance(node, dict):
            keys = list(node.keys())
            key = fdp.PickValueInList(keys) if keys and fdp.ConsumeBool() else fdp.ConsumeUnicodeNoSurrogates(12)
            node[key] = fuzzed_value(fdp)
        elif isinstance(node, list) and node:
            node[fdp.ConsumeIntInRange(0, len(node) - 1)] = fuzzed_value(fdp)
    return table


def test_one_input(data: bytes) -> None:
    if data[:1] == b"\x00":                           # structured: a shipped scenario, mutated
        table = mutated_seed(data[1:])
    else:                                              # raw TOML text
        try:
            table = tomllib.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError):
            return
    try:
        scenario = parse_scenario(table, FILE)
        scenario.results_dir
    except OrchestratorError:
        return
    except RecursionError:      # TOML nesting deeper than Python's stack: tomllib's limit, not ours
        return


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
