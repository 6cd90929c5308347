"""``casestudy``: the seed's heave step through the running graph (EFFORT loop in the driver), beside
the simulation of the same case on the virtual device's plant."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from rosutil import executable_path


@pytest.mark.timeout(480)
def test_the_heave_step_through_the_graph_is_measured_beside_the_simulated_step(tmp_path) -> None:
    """The case runs three times through the graph, recorded, and both figure sets come back.

    Asserted: no fault in any run, and the median rise time of the runs equals the simulation's
    within 20 % (both are set by the leg speed limit, 32 mm/s). A single run is not enough: a host
    stall right at the step (this 2-core machine runs the whole graph and more) can spoil its
    figures. Not asserted: overshoot and steady-state error, which such stalls set
    (docs/tuning.md).
    """
    proc = subprocess.run([str(executable_path("hexapod_bringup", "casestudy")), "--case", "heave",
                           "--feedforward", "on", "--runs", "3", "--json", "--keep", str(tmp_path / "runs"),
                           "--plots", str(tmp_path / "plots")],
                          capture_output=True, text=True, timeout=420)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    results = out["results"]
    assert [(r["case"], r["feedforward"], r["mode"], r["run"]) for r in results] == [
        ("heave", True, "effort_in_driver", run) for run in (1, 2, 3)]
    sim = results[0]["simulation"]
    figures = f"graph {[r['graph'] for r in results]}, simulation {sim}"
    for r in results:
        assert not r["graph"]["faults"], figures
        assert r["graph"]["samples"] > 1000, figures  # legs/state at 500 Hz over 4 s
        assert set(r["graph"]["pose"]) == set(sim["pose"]) == {
            "rise_time_s", "overshoot_percent", "settling_time_s", "steady_state_error"}
    rise = float(np.median([r["graph"]["pose"]["rise_time_s"] for r in results]))
    assert rise == pytest.approx(sim["pose"]["rise_time_s"], rel=0.2), figures
    for name in ("heave_ff", "heave_ff_2", "heave_ff_3"):
        assert (tmp_path / "runs" / name / "metadata.yaml").is_file()
    assert out["plots"] == [str(tmp_path / "plots" / "heave_ff_graph_pose.png")]
    assert (tmp_path / "plots" / "heave_ff_graph_pose.png").stat().st_size > 20_000
