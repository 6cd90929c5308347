"""The whole closed loop, each node its own process: trajectory -> ik, inverse_dynamics -> pid
-> driver -> virtual device (MuJoCo) -> driver -> fk. A heave step settles; the run is recorded.

Twice: in LENGTH mode (the device's own position servo closes the fast loop,
so the graph's latency on a shared machine does not matter) and in EFFORT
mode with the length loop in the driver process (``effort_in_driver``: the
PC-side PID with the Newton-Euler feed-forward, no DDS hop inside the loop;
docs/tuning.md). The EFFORT case studies' figures come from the simulated
plant (tests/core/test_casestudy.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from hexapod.design import load_design
from hexapod_msgs.msg import DriverState, PlatformState

from hexapod_bringup.graph import closed_loop
from hexapod_bringup.runner import NodeSpec, RunningGraph
from hexapod_ros.qos import LATCHED_QOS, STREAM_QOS

STEP = -0.005  # m, heave
START = 9.0  # s after the trajectory node starts: the engage ramp takes about 4 s


@pytest.mark.timeout(180)
def test_heave_step_through_the_full_loop_settles_and_is_recorded(ros, tmp_path) -> None:
    from hexapod.bag import BagReader

    design = load_design("miniature")
    h0 = design.geometry.home_height
    truth: list[PlatformState] = []
    estimate: list[PlatformState] = []
    states: list[DriverState] = []
    ros.node.create_subscription(PlatformState, "virtual_device/truth", truth.append, STREAM_QOS)
    ros.node.create_subscription(PlatformState, "platform/state", estimate.append, STREAM_QOS)
    ros.node.create_subscription(DriverState, "driver/state", states.append, LATCHED_QOS)
    nodes = closed_loop("miniature", str(tmp_path / "tty"), {
        "signal": "step", "axis": "z", "amplitude": STEP, "start_time": START, "rate": 100.0}, mode="length")
    bag = tmp_path / "run"
    nodes.insert(0, NodeSpec("record", "hexapod_tools", "record",
                             {"output": str(bag), "topics": ["/legs/setpoint", "/legs/state", "/legs/command",
                                                              "/platform/setpoint", "/platform/state",
                                                              "/driver/state"]}))
    with RunningGraph(nodes, tmp_path / "logs") as graph:
        assert ros.spin_until(lambda: any(s.state == DriverState.ENGAGED for s in states), 60.0), \
            graph.tail("driver")
        assert ros.spin_until(lambda: len(truth) > 0 and truth[-1].header.stamp.sec > 0, 20.0)
        t_engaged = ros.node.get_clock().now()
        # Wait until the step is well past (start time counts from the trajectory node's start).
        ros.spin_until(lambda: bool(graph.dead()), START + 6.0)
        assert not graph.dead(), {name: graph.tail(name) for name in graph.dead()}
        assert states[-1].state == DriverState.ENGAGED, states[-1].reason
        recent = truth[-25:]
        z = np.array([m.pose.position.z for m in recent])
        assert np.all(np.abs(z - (h0 + STEP)) < 0.5e-3), z - h0
        xy = np.array([[m.pose.position.x, m.pose.position.y] for m in recent])
        assert np.all(np.abs(xy) < 0.5e-3)
        # The estimate from legs and IMU agrees with the simulated truth.
        ze = np.array([m.pose.position.z for m in estimate[-25:]])
        assert np.all(np.abs(ze - (h0 + STEP)) < 0.5e-3)
        del t_engaged
    reader = BagReader(bag)
    counts = reader.message_counts
    assert counts.get("/legs/state", 0) > 500 and counts.get("/legs/command", 0) > 500, counts
    assert counts.get("/platform/setpoint", 0) > 500


#: Settling figures of the EFFORT loop. The driver's loop answers a sample in
#: about 0.4 ms (median), but on a shared 2-core machine the operating system
#: holds a process back now and then (p99 10-50 ms, bench/bench_loop.py). The
#: device then stops its outputs after three feedback periods without a new
#: EFFORT command (docs/protocol.md, ACTUATOR_COMMAND), and the graphs' virtual
#: device lets its world stand still while it is held back instead of catching
#: up in bursts (hexapod_bringup.graph.VIRTUAL_DEVICE_MAX_LAG). Measured over the
#: last 2 s of five runs: median 0.065-0.11 mm, 90 % 0.13-0.50 mm, max
#: 0.21-2.6 mm. The tail comes from disturbance events that are still open
#: (docs/tuning.md), so only the median is asserted: where the platform sits.
EFFORT_MEDIAN_TOLERANCE = 0.15e-3  # m
MAX_FORCE = load_design("miniature").actuator.max_force  # N: the loop's output limit (the shipped gains')


@pytest.mark.timeout(180)
def test_heave_step_with_the_length_loop_in_the_driver_settles(ros, tmp_path) -> None:
    from hexapod_msgs.msg import PidState

    design = load_design("miniature")
    h0 = design.geometry.home_height
    truth: list[PlatformState] = []
    states: list[DriverState] = []
    pid: list[PidState] = []
    ros.node.create_subscription(PlatformState, "virtual_device/truth", truth.append, STREAM_QOS)
    ros.node.create_subscription(DriverState, "driver/state", states.append, LATCHED_QOS)
    ros.node.create_subscription(PidState, "pid/state", pid.append, STREAM_QOS)
    nodes = closed_loop("miniature", str(tmp_path / "tty"), {
        "signal": "step", "axis": "z", "amplitude": STEP, "start_time": START, "rate": 100.0},
        mode="effort_in_driver")
    assert "pid" not in {n.name for n in nodes}
    for node in nodes:
        if node.name == "driver":
            node.parameters["loop.state_decimation"] = 10  # pid/state at 50 Hz: less load on this process
    with RunningGraph(nodes, tmp_path / "logs") as graph:
        assert ros.spin_until(lambda: any(s.state == DriverState.ENGAGED for s in states), 60.0), \
            graph.tail("driver")
        ros.spin_until(lambda: bool(graph.dead()), START + 4.0)
        n0 = len(truth)
        ros.spin_until(lambda: bool(graph.dead()), 2.0)  # the last 2 s, well after the step
        assert not graph.dead(), {name: graph.tail(name) for name in graph.dead()}
        assert states[-1].state == DriverState.ENGAGED, (states[-1].reason, graph.tail("driver"))
        log = graph.tail("driver")
    z = np.array([m.pose.position.z for m in truth[n0:]]) - (h0 + STEP)
    xy = np.array([[m.pose.position.x, m.pose.position.y] for m in truth[n0:]])
    figures = (f"|z - target| median {np.median(np.abs(z)) * 1e3:.3f} mm, 90 % {np.quantile(np.abs(z), 0.9) * 1e3:.3f} "
               f"mm, max {np.max(np.abs(z)) * 1e3:.3f} mm over {len(z)} samples; |xy| 90 % "
               f"{np.quantile(np.abs(xy), 0.9) * 1e3:.3f} mm")
    print(figures)
    assert len(z) > 80, figures  # truth at 50 Hz
    assert np.median(np.abs(z)) < EFFORT_MEDIAN_TOLERANCE, figures
    assert np.median(np.abs(xy)) < EFFORT_MEDIAN_TOLERANCE, figures
    # The loop ran in the driver, in EFFORT mode, with the feed-forward.
    assert "in-process length loop" in log
    assert len(pid) > 50 and pid[-1].feedforward_active
    # Output = P + I + D + feed-forward, clipped at the force limit on the legs flagged saturated.
    last = pid[-1]
    output = np.array(last.output)
    total = np.array(last.p_term) + last.i_term + np.array(last.d_term) + last.feedforward
    saturated = np.array(last.saturated, dtype=bool)
    np.testing.assert_allclose(output[~saturated], total[~saturated], atol=1e-9)
    np.testing.assert_allclose(output[saturated], np.clip(total[saturated], -MAX_FORCE, MAX_FORCE), atol=1e-9)
    assert np.all(np.abs(total[saturated]) >= MAX_FORCE - 1e-9)
