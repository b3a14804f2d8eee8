"""A controller gain change in the flexible-joint loop (flex1: §7, §8 of the flexible-joint paper)."""
import pytest

from orchestrator.testing import assert_coordinated, assert_ultimate_error_below

# §8: with the paper's gains (k0 = 65) and the master tracking 1 + 0.5 sin t, the error settles to the
# amplitude of the linear error map at w = 1 rad/s, 0.0076 rad (the paper's figure shows < 0.01 rad).
PAPER_ULTIMATE_AMPLITUDE = 0.0076


def test_the_papers_gains_synchronize(robosync_simulate):
    run = robosync_simulate("flex1", stop_time=20.0)
    assert_coordinated(run, tolerance=0.01, after=10.0)
    assert_ultimate_error_below(run, 1.1 * PAPER_ULTIMATE_AMPLITUDE)


def test_a_larger_k0_inside_the_stable_range_gives_a_smaller_ultimate_error(robosync_simulate):
    """§7: the ultimate amplitude falls as k0 grows, up to the stability limit of lambda(s) (k0 ~ 85)."""
    errors = {}
    for k0 in (45.0, 60.0):
        run = robosync_simulate("flex1", {"controller.k0": k0}, stop_time=20.0)
        assert_coordinated(run, tolerance=0.012, after=10.0)
        errors[k0] = run.max_abs_error_after(18.0)[1]
    assert errors[60.0] < errors[45.0], errors


def test_a_k0_past_the_stability_limit_does_not_synchronize(robosync_simulate):
    run = robosync_simulate("flex1", {"controller.k0": 120.0}, stop_time=20.0)
    with pytest.raises(AssertionError, match="not coordinated|the run stopped"):
        assert_coordinated(run, tolerance=0.01, after=10.0)
