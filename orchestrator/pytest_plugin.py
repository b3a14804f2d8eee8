"""pytest plugin of robosync, loaded through the `pytest11` entry point once the package is installed.

Fixtures:

- `robosync_simulate`: `orchestrator.testing.simulate` writing into the test's own temporary
  directory (one sub-directory per call), so tests never write into the working directory;
- `robosync_fmus_dir`: the directory of the built FMUs (`fmi2/`, `fmi3/`) of the installed package;
- `robosync_scenarios_dir`: the directory of the shipped scenarios.

Markers:

- `@pytest.mark.robosync_netns`: the test needs a loopback-only network namespace (a CAN bus over
  `udp_multicast`); skipped elsewhere, for example `unshare --net sh -c 'ip link set lo up; pytest ...'`
  runs it;
- `@pytest.mark.robosync_native`: the test needs the native stepping library; skipped without it.

The assert helpers and CAN events are plain functions and classes of `orchestrator.testing`:

    from orchestrator.testing import CanDropout, assert_coordinated, assert_flag_raised

    def test_dropout_raises_the_fault_flag(robosync_simulate):
        run = robosync_simulate("flex1_can", stop_time=3.0,
                                can_events=[CanDropout("master_encoders", 2.0, 2.2)])
        assert_flag_raised(run, "controller.safe_mode", between=(2.0, 2.2))
"""
from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from . import __version__
from .resources import data_root, fmus_dir, is_installed, native_library_path, scenarios_dir

# orchestrator.testing (numpy, fmpy, the run pipeline) is imported by the hooks and fixtures that use it:
# the plugin is loaded at the start of every pytest session of an environment with robosync installed.

__all__ = ["robosync_simulate", "robosync_fmus_dir", "robosync_scenarios_dir"]

_MARKERS = {
    "robosync_netns": "the test needs a loopback-only network namespace (CAN over udp_multicast); skipped elsewhere",
    "robosync_native": "the test needs the native stepping library; skipped without it",
}


def pytest_configure(config: pytest.Config) -> None:
    for name, text in _MARKERS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


def pytest_report_header(config: pytest.Config) -> str:
    return f"robosync {__version__} ({'installed package' if is_installed() else 'repository'}: {data_root()})"


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("robosync_netns") is not None:
        from .testing import in_loopback_namespace
        if not in_loopback_namespace():
            pytest.skip("needs a loopback-only network namespace (unshare --net): interfaces besides lo are up")
    if item.get_closest_marker("robosync_native") is not None:
        if not native_library_path().is_file():
            pytest.skip(f"needs the native stepping library ({native_library_path()} is not built)")


@pytest.fixture
def robosync_simulate(tmp_path: Path):
    """`simulate(scenario, overrides=None, **options)` with output_dir in this test's tmp_path.

    Same arguments as `orchestrator.testing.simulate`; each call gets its own directory
    (`run1`, `run2`, ...) unless `output_dir` is given. Returns an `orchestrator.testing.Simulation`.
    """
    from .testing import simulate
    counter = itertools.count(1)

    def run(scenario, overrides=None, **options):
        options.setdefault("output_dir", tmp_path / f"run{next(counter)}")
        return simulate(scenario, overrides, **options)
    return run


@pytest.fixture(scope="session")
def robosync_fmus_dir() -> Path:
    """The built FMUs of the package: `fmi2/<Name>.fmu`, `fmi3/<Name>.fmu` below it."""
    return fmus_dir()


@pytest.fixture(scope="session")
def robosync_scenarios_dir() -> Path:
    """The shipped scenarios (`flex1.toml`, `flex1_can.toml`, ...)."""
    return scenarios_dir()
