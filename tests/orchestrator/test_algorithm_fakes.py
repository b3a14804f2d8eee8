"""Master algorithms on fake slaves, against closed forms of the sampled loop.

Loop: plant x' = u (ZOH, exact), controller y = -k x (direct feedthrough).
Gauss-Seidel at a communication point feeds the controller the plant output of
the same point:  x_{n+1} = (1 - h k) x_n.
Jacobi reads every output before setting inputs, so the feedthrough output lags
one step:  x_{n+1} = x_n - h k x_{n-1}.
"""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.algorithm import GAUSS_SEIDEL, JACOBI, READ, WRITE, compile_schedule
from orchestrator.channels import DelayChannel
from orchestrator.execution import Execution, RunSettings
from orchestrator.recorder import MemoryRecorder
from orchestrator.system import Connection, Instance, SystemStructure, validate

from fakes import FakeSlave, gain_description, gain_model, integrator_description, integrator_model

K, H, X0 = 2.0, 0.01, 1.0


def loop_system(controller_multiple=1, channel=None):
    plant = Instance("plant", integrator_description())
    controller = Instance("controller", gain_description(), {"k": K}, controller_multiple)
    connections = [Connection("plant.y", "controller.u")]
    channels = []
    if channel is None:
        connections.append(Connection("controller.y", "plant.u"))
    else:
        channels.append(channel)
    return SystemStructure({"plant": plant, "controller": controller}, connections, channels)


def run(system, algorithm, steps=50, recorded=("plant.y", "controller.y")):
    slaves = {"plant": FakeSlave(system.instances["plant"].description, "plant", integrator_model()),
              "controller": FakeSlave(system.instances["controller"].description, "controller", gain_model())}
    memory = MemoryRecorder()
    execution = Execution(system, slaves, RunSettings(steps * H, H, 0.0, algorithm), [memory], list(recorded))
    result = execution.run()
    return result, memory, slaves


def test_gauss_seidel_matches_the_sampled_closed_form():
    system = loop_system()
    assert validate(system) == []
    result, memory, _ = run(system, GAUSS_SEIDEL)
    assert result.completed
    n = np.arange(51)
    np.testing.assert_allclose(memory["plant.y"], X0 * (1 - H * K) ** n, rtol=1e-13)
    np.testing.assert_allclose(memory["controller.y"], -K * memory["plant.y"], rtol=1e-13)
    np.testing.assert_allclose(memory.time, n * H, rtol=0, atol=1e-15)


def test_jacobi_lags_feedthrough_by_one_step():
    result, memory, _ = run(loop_system(), JACOBI)
    # initialization resolves inputs in dependency order, so the first step sees y_0 = -k x_0
    x = [X0, X0 * (1 - H * K)]
    for _ in range(49):
        x.append(x[-1] - H * K * x[-2])
    np.testing.assert_allclose(memory["plant.y"], x, rtol=1e-13)


def test_multi_rate_controller_holds_its_output():
    result, memory, slaves = run(loop_system(controller_multiple=5), GAUSS_SEIDEL)
    y = memory["plant.y"]
    # the controller samples x every 5 steps and holds u: x_{5(j+1)} = (1 - 5 h k) x_{5j}, linear in between
    j = np.arange(11)
    np.testing.assert_allclose(y[::5], X0 * (1 - 5 * H * K) ** j, rtol=1e-12)
    np.testing.assert_allclose(y[1:5], X0 * (1 - np.arange(1, 5) * H * K), rtol=1e-12)
    calls = slaves["controller"].step_calls
    assert [t for t, _ in calls] == pytest.approx([5 * H * i for i in range(10)])
    assert all(h == pytest.approx(5 * H) for _, h in calls)


def test_multi_rate_last_period_is_clipped_to_the_stop_time():
    _, _, slaves = run(loop_system(controller_multiple=4), GAUSS_SEIDEL, steps=10)
    calls = slaves["controller"].step_calls
    assert [round(t / H) for t, _ in calls] == [0, 4, 8]
    assert calls[-1][1] == pytest.approx(2 * H)
    assert sum(h for _, h in calls) == pytest.approx(10 * H)


def test_delay_channel_delays_by_k_steps():
    channel = DelayChannel(["controller.y"], ["plant.u"], k=2)
    system = loop_system(channel=channel)
    assert validate(system) == []
    _, memory, _ = run(system, GAUSS_SEIDEL)
    x = [X0]
    for n in range(50):
        u = -K * x[n - 2] if n >= 2 else 0.0   # start value of plant.u until the FIFO fills
        x.append(x[n] + H * u)
    np.testing.assert_allclose(memory["plant.y"], x, rtol=1e-13)
    assert channel.statistics()["sent"] == 51


def test_gauss_seidel_schedule_order_reads_plants_first():
    schedule = compile_schedule(loop_system(), GAUSS_SEIDEL, ["plant.y"])
    order = [(op.kind, schedule.instances[op.target]) for op in schedule.operations]
    assert order == [(READ, "plant"), (WRITE, "controller"), (READ, "controller"), (WRITE, "plant")]


def test_error_mid_run_stops_and_reports_where():
    system = loop_system()
    slaves = {"plant": FakeSlave(system.instances["plant"].description, "plant", integrator_model(),
                                 fail_at_time=0.2),
              "controller": FakeSlave(system.instances["controller"].description, "controller", gain_model())}
    memory = MemoryRecorder()
    result = Execution(system, slaves, RunSettings(1.0, H), [memory], ["plant.y"]).run()
    assert not result.completed
    assert result.steps_done == 20 and result.time_reached == pytest.approx(0.2)
    assert "instance 'plant'" in str(result.error) and "fakeDoStep" in str(result.error)
    assert len(memory.time) == 21                     # rows 0..20 were recorded before the failure
    assert all(s.closed for s in slaves.values())
    assert "terminate" not in slaves["plant"].log


class ExplodingChannel(DelayChannel):
    """A plug-in channel whose own error type is not an OrchestratorError."""

    def receive(self, step, time):
        if step == 7:
            raise RuntimeError("bus off")
        return super().receive(step, time)


def test_a_plug_in_error_in_a_channel_becomes_a_channel_error():
    system = loop_system(channel=ExplodingChannel(["controller.y"], ["plant.u"], k=0))
    result, memory, slaves = run(system, GAUSS_SEIDEL)
    assert not result.completed and result.steps_done == 7
    assert "channel 0 (ExplodingChannel) failed at step 7" in str(result.error)
    assert "RuntimeError: bus off" in str(result.error)
    assert len(memory.time) == 7 and all(s.closed for s in slaves.values())


def test_ctrl_c_stops_cleanly_with_the_rows_so_far():
    from orchestrator.errors import InterruptedRun

    class Interrupting(DelayChannel):
        def send(self, step, time, values):
            if step == 3:
                raise KeyboardInterrupt
            super().send(step, time, values)
    result, memory, _ = run(loop_system(channel=Interrupting(["controller.y"], ["plant.u"], k=0)), GAUSS_SEIDEL)
    assert isinstance(result.error, InterruptedRun) and result.error.exit_code == 130
    assert result.steps_done == 3 and len(memory.time) == 3
