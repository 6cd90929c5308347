"""The host-side driver against the virtual device through a real pty (threads, no ROS)."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("serial")

from hexapod.design import load_design  # noqa: E402
from hexapod.device.driver import DeviceDriver, DriverConfig, design_home_lengths  # noqa: E402
from hexapod.device.estimation import DeviceClock, LegVelocityEstimator  # noqa: E402
from hexapod.device.shim import CorruptingRelay  # noqa: E402
from hexapod.device.virtual_device import VirtualDevice  # noqa: E402
from hexapod.protocol import CommandMode, DeviceState, Fault  # noqa: E402

DESIGN = load_design("miniature")
ACT = DESIGN.actuator


def wait_for(condition, timeout: float, driver: DeviceDriver | None = None, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if driver is not None:
            driver.tick()
        time.sleep(step)
    return bool(condition())


class Session:
    """A virtual device (simple plant) in a thread and a driver on its symlink."""

    def __init__(self, tmp_path, **config) -> None:
        self.link = str(tmp_path / "hexapod-tty")
        self.device = VirtualDevice.from_design(DESIGN, plant="simple", link=self.link).start()
        self.legs: list = []
        self.imu: list = []
        self.states: list = []
        defaults = {"engage_speed": 0.03, "handshake_timeout": 2.0}
        self.driver = DeviceDriver(DESIGN, DriverConfig(url=self.link, **{**defaults, **config}),
                                   on_legs=self.legs.append, on_imu=self.imu.append,
                                   on_status=self.states.append)

    def engage(self) -> None:
        ok, message = self.driver.open()
        assert ok, message
        assert self.driver.engage()[0]
        assert wait_for(lambda: self.driver.status.state == DeviceState.ENGAGED, 5.0, self.driver)
        n = len(self.legs)
        assert wait_for(lambda: len(self.legs) > n + 1, 1.0, self.driver)  # sampled once ENGAGED

    def stream(self, mode: CommandMode, values, seconds: float, period: float = 0.01) -> list:
        results = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            results.append(self.driver.command(mode, values(time.monotonic()) if callable(values)
                                               else values))
            self.driver.tick()
            time.sleep(period)
        return results

    def close(self) -> None:
        self.driver.close()
        self.device.close()


@pytest.fixture
def session(tmp_path):
    s = Session(tmp_path)
    try:
        yield s
    finally:
        s.close()


@pytest.mark.timeout(60)
def test_handshake_engage_and_length_commands_move_the_legs(session) -> None:
    session.engage()
    home = design_home_lengths(DESIGN)
    assert np.all(np.abs(session.legs[-1].lengths - home) < 0.0005)
    target = home + 0.004
    session.stream(CommandMode.LENGTH, target, 1.0)
    np.testing.assert_allclose(session.legs[-1].lengths, target, atol=1e-4)
    assert session.driver.counters.commands_clamped_stroke == 0
    assert session.driver.decoder_stats["crc_errors"] == 0


@pytest.mark.timeout(60)
def test_commands_outside_the_stroke_or_too_fast_are_clamped_and_counted(session) -> None:
    session.engage()
    results = session.stream(CommandMode.LENGTH, np.full(6, ACT.max_length + 0.02), 0.3)
    assert all(r.sent and r.clamped_stroke and r.clamped_speed for r in results[:5])
    c = session.driver.counters
    assert c.commands_clamped_stroke == len(results) and c.commands_clamped_speed > 0
    # The device never saw a length beyond the stroke (less the margin).
    assert session.device.firmware.counters.lengths_clamped == 0
    lengths = np.array([r.lengths for r in session.legs[-40:]])
    times = np.array([r.device_time for r in session.legs[-40:]])
    speed = np.polyfit(times, lengths[:, 0], 1)[0]
    assert 0.5 * ACT.max_speed < speed <= ACT.max_speed * 1.05


@pytest.mark.timeout(60)
def test_the_driver_itself_limits_the_commanded_speed(session) -> None:
    """The length commands the device receives move no faster than the actuator speed: the driver's
    clamp, not the servo's own limit (the simulated servo is limited to 32 mm/s as well)."""
    session.engage()
    with session.device.lock:
        start = session.device.firmware.target
    far = start + 0.012  # m: within the stroke, a jump of 12 mm
    began = time.monotonic()
    results = session.stream(CommandMode.LENGTH, far, 0.05)
    elapsed = time.monotonic() - began
    assert all(r.sent and r.clamped_speed and not r.clamped_stroke for r in results)
    time.sleep(0.02)  # the last command reaches the device
    with session.device.lock:
        moved = session.device.firmware.target - start
    # Each command may advance max_speed times the time since the previous one (or a period).
    assert np.all(moved > 0)
    assert moved.max() <= ACT.max_speed * (elapsed + 0.02) + 1e-6
    assert moved.max() < 0.25 * 0.012


@pytest.mark.timeout(60)
def test_non_finite_commands_are_refused_whole_and_do_not_feed_the_watchdog(session) -> None:
    session.engage()
    bad = design_home_lengths(DESIGN).copy()
    bad[3] = np.nan
    sent_before = session.driver.counters.commands_sent
    results = session.stream(CommandMode.LENGTH, bad, 0.8)
    assert not any(r.sent for r in results)
    assert session.driver.counters.commands_rejected_non_finite == len(results)
    assert session.driver.counters.commands_sent == sent_before
    inf = session.driver.command(CommandMode.EFFORT, [0, 0, np.inf, 0, 0, 0])
    assert not inf.sent
    # 0.8 s of refused commands: the command watchdog (0.5 s) parked the platform.
    assert session.driver.status.state in (DeviceState.PARKING, DeviceState.PARKED)
    assert session.driver.counters.watchdog_parks == 1


@pytest.mark.timeout(60)
def test_effort_commands_are_clamped_to_the_rated_force(session) -> None:
    session.engage()
    results = session.stream(CommandMode.EFFORT, np.full(6, 80.0), 0.1)
    assert all(r.clamped_force for r in results)
    assert session.device.firmware.counters.efforts_clamped == 0
    assert session.device.firmware.mode == CommandMode.EFFORT


@pytest.mark.timeout(60)
def test_a_lost_device_is_a_fault_and_a_new_one_is_not_engaged_until_asked(session, tmp_path) -> None:
    session.engage()
    session.stream(CommandMode.LENGTH, design_home_lengths(DESIGN), 0.2)
    session.device.close()
    assert wait_for(lambda: session.driver.status.state == DeviceState.FAULT, 3.0, session.driver)
    assert "port lost" in session.driver.status.reason
    session.device = VirtualDevice.from_design(DESIGN, plant="simple", link=session.link).start()
    assert wait_for(lambda: session.driver.connected, 5.0, session.driver)
    assert session.driver.status.state == DeviceState.PARKED
    assert "engage to resume" in session.driver.status.reason
    results = session.stream(CommandMode.LENGTH, design_home_lengths(DESIGN), 0.2)
    assert not any(r.sent for r in results)
    assert session.device.firmware.state == DeviceState.PARKED
    assert session.driver.counters.link_losses == 1 and session.driver.counters.reconnects == 1
    assert session.driver.engage()[0]
    assert wait_for(lambda: session.driver.status.state == DeviceState.ENGAGED, 5.0, session.driver)


@pytest.mark.timeout(60)
def test_commands_are_refused_while_a_device_found_engaged_after_a_reconnection_is_parked(
        tmp_path) -> None:
    # No command watchdog: its PARK would wait in the stalled device's input and park it first.
    session = Session(tmp_path, command_timeout=0.0)
    try:
        _refused_after_reconnection(session)
    finally:
        session.close()


def _refused_after_reconnection(session: Session) -> None:
    session.engage()
    home = design_home_lengths(DESIGN)
    # The device stalls (its clock too, so its watchdog does not trip): the driver loses the link.
    session.device.stop()
    assert wait_for(lambda: session.driver.status.state == DeviceState.FAULT, 3.0, session.driver)
    answers = []

    def on_status(status) -> None:
        session.states.append(status)
        if status.state == DeviceState.ENGAGED and "reconnected" in status.reason:
            answers.append(session.driver.command(CommandMode.LENGTH, home))  # before PARK is done

    session.driver.on_status = on_status
    session.device.start()
    assert wait_for(lambda: session.driver.status.state == DeviceState.PARKED, 5.0, session.driver)
    assert answers, [(s.state.name, s.reason) for s in session.states[-5:]]
    assert not any(a.sent for a in answers) and all("engage to resume" in a.reason for a in answers)
    assert session.driver.engage()[0]
    assert wait_for(lambda: session.driver.status.state == DeviceState.ENGAGED, 5.0, session.driver)
    assert session.driver.command(CommandMode.LENGTH, home).sent


@pytest.mark.timeout(60)
def test_reconnection_backs_off_while_the_port_is_missing(tmp_path) -> None:
    link = str(tmp_path / "nothing-here")
    driver = DeviceDriver(DESIGN, DriverConfig(url=link, reconnect_backoff_initial=0.05,
                                               reconnect_backoff_max=0.4))
    ok, message = driver.open()
    assert not ok and "cannot open" in message
    attempts = []
    original = driver._connect

    def counting(now):
        attempts.append(now)
        original(now)

    driver._connect = counting
    wait_for(lambda: False, 2.0, driver)
    gaps = np.diff(attempts)
    assert len(attempts) >= 4
    assert np.all(np.diff(gaps[:3]) > 0)  # growing
    assert gaps.max() < 0.4 + 0.1  # capped
    driver.close()


@pytest.mark.timeout(60)
def test_a_device_of_another_protocol_version_is_refused(tmp_path) -> None:
    link = str(tmp_path / "v2")
    with VirtualDevice.from_design(DESIGN, plant="simple", link=link, protocol_version=2) as device:
        device.start()
        driver = DeviceDriver(DESIGN, DriverConfig(url=link))
        ok, message = driver.open()
        driver.close()
    assert not ok and "protocol version 2" in message


@pytest.mark.timeout(60)
def test_estop_stops_and_reset_returns_to_parked(session) -> None:
    session.engage()
    assert session.driver.estop()[0]
    assert wait_for(lambda: session.driver.status.state == DeviceState.FAULT, 2.0, session.driver)
    assert session.driver.status.faults & Fault.ESTOP
    assert not session.driver.engage()[0]
    assert session.driver.reset()[0]
    assert wait_for(lambda: session.driver.status.state == DeviceState.PARKED, 2.0, session.driver)


@pytest.mark.timeout(60)
def test_corrupted_bytes_cost_exactly_the_frames_they_hit(tmp_path) -> None:
    device_link = str(tmp_path / "device")
    host_link = str(tmp_path / "host")
    device = VirtualDevice.from_design(DESIGN, plant="simple", link=device_link).start()
    relay = CorruptingRelay(device_link, host_link, seed=11)
    driver = DeviceDriver(DESIGN, DriverConfig(url=host_link, engage_speed=0.03))
    try:
        assert driver.open()[0]
        assert driver.engage()[0]
        assert wait_for(lambda: driver.status.state == DeviceState.ENGAGED, 5.0, driver)
        stats0 = driver.decoder_stats
        gaps0 = driver.device_status.rx_sequence_gaps
        relay.arm(to_host=25, to_device=25, spacing=200)
        home = design_home_lengths(DESIGN)
        end = time.monotonic() + 10.0
        while time.monotonic() < end and any(r.budget for r in relay.reports()):
            driver.command(CommandMode.LENGTH, home)
            driver.tick()
            time.sleep(0.005)
        wait_for(lambda: False, 0.3, driver)  # a STATUS after the last flip
        to_host, to_device = relay.reports()
        assert to_host.flips == 25 and to_device.flips == 25
        stats = driver.decoder_stats
        lost = stats["sequence_gaps"] - stats0["sequence_gaps"]
        rejected = sum(stats[k] - stats0[k] for k in
                       ("crc_errors", "cobs_errors", "length_errors", "unknown_type", "bad_version",
                        "bad_payload"))
        assert lost == to_host.frames_damaged
        assert to_host.flips <= rejected <= 2 * to_host.flips
        assert driver.device_status.rx_sequence_gaps - gaps0 == to_device.frames_damaged
        assert driver.status.state == DeviceState.ENGAGED
    finally:
        driver.close()
        relay.close()
        device.close()


def test_velocity_estimator_follows_a_quantised_ramp_without_lag_in_steady_state() -> None:
    est = LegVelocityEstimator(bandwidth=15.0)
    count = 0.0489e-3  # m per count
    speed = 0.012
    v = None
    for k in range(400):
        t = k * 0.005
        lengths = np.round((0.17 + speed * t) / count) * count * np.ones(6)
        _, v = est.update(t, lengths)
    np.testing.assert_allclose(v, speed, rtol=0.05)


def test_device_clock_takes_the_fastest_sample_and_follows_drift() -> None:
    rng = np.random.default_rng(5)
    clock = DeviceClock(drift=0.01)
    offset = 1000.0
    errors, delays = [], []
    for k in range(2000):
        device_t = k * 0.005
        true_host = device_t * 1.003 + offset  # device clock 0.3 % slow
        delay = 0.0005 + rng.exponential(0.002)  # 0.5 ms at best, 2.5 ms on average
        delays.append(delay)
        errors.append(clock.stamp(device_t, true_host + delay) - true_host)
    errors = np.array(errors[200:])
    # The stamps carry the smallest delay (0.5 ms, unknowable) but not its jitter; between
    # fast samples the offset estimate creeps up by at most the drift allowance (1 %).
    assert np.all((errors > 0.0) & (errors < 0.0005 + 0.001))
    assert errors.std() < 0.1 * np.std(delays)


def test_stream_rates_count_by_device_time_so_a_backlog_read_at_once_is_no_rate_drop() -> None:
    from hexapod.device.driver import _RateMeter

    meter = _RateMeter()
    # 200 Hz for 2 s of device time; the host reads the last 0.3 s only at the end, at once.
    for k in range(400):
        t = k * 0.005
        meter.add(t, arrival=min(t, 1.7) + 100.0)
    assert meter.rate(101.7) == 200.0  # by arrival, 140 frames came in the last second
    # Every tenth frame lost: the rate says so.
    lossy = _RateMeter()
    for k in range(400):
        if k % 10:
            lossy.add(k * 0.005, arrival=k * 0.005)
    assert lossy.rate(2.0) == 180.0
    # Nothing for more than a second of host time: 0; a new device clock starts afresh.
    assert meter.rate(102.8) == 0.0
    meter.add(0.0, arrival=103.0)
    meter.add(0.005, arrival=103.005)
    assert meter.rate(103.01) == 2.0
