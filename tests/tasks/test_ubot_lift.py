"""The heavy-lifting task `ubot_lift` (thesis 5.3): early end, latched falls, cost 5.16 term by term."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.factory import build_task, make_policy
from varisk_cli.tasks.base import total_cost
from varisk_cli.tasks.registry import get_task_class
from varisk_cli.tasks.ubot_lift import LiftParams, UbotLift

ROOT = Path(__file__).resolve().parents[2]
#: a lift that reaches the goal: the elbow kept folded, ~0.9 s (the shipped start is the straight line)
INITIAL = np.array([0.6, 2.2, 1.8, 1.6, 0.3, 0.3, 0.3])
#: a straight line in joint space, 0.45 s: falls forward
STRAIGHT = np.array([0.86, 1.30, 1.91, 0.83, 0.15, 0.15, 0.15])


@pytest.fixture(scope="module")
def task() -> UbotLift:
    policy = make_policy({"kind": "lift_spline", "bounds": dict(UbotLift.default_bounds), "settings": {}})
    t = get_task_class("ubot_lift")(LiftParams(), policy)
    assert isinstance(t, UbotLift)
    return t


def test_early_end_at_the_goal(task: UbotLift) -> None:
    r = task.rollout(INITIAL, np.random.default_rng(0))
    p = task.params
    assert not r.failed and r.info["reached"] == 1.0
    h, speed = r.series["bottle"][:, 2], r.series["bottle_speed"]
    ok = (h >= task.goal_height - p.goal_tolerance) & (speed <= p.goal_speed)
    assert ok[-1] and not ok[:-1].any()  # ends at the first sample that meets the goal
    assert r.info["end_time"] == pytest.approx(r.series["t"][-1]) and r.info["end_time"] < p.horizon - 1.0
    # every term is the rectangle rule over the stored samples, up to the end only
    dt = 1.0 / p.record_hz
    assert r.terms["wheel_x"] == pytest.approx(np.sum(r.series["wheel_x"] ** 2) * dt)
    assert r.terms["pitch_rate"] == pytest.approx(np.sum(r.series["pitch_rate"] ** 2) * dt)
    assert r.terms["height_error"] == pytest.approx(np.sum((task.goal_height - h) ** 2) * dt)
    assert r.terms["power"] == pytest.approx(np.sum(r.series["power"]) * dt)
    assert r.series["t"][0] == 0.0 and r.series["wheel_x"][0] == pytest.approx(0.0, abs=1e-3)


def test_a_fall_is_latched_and_costs_its_pose_until_T(task: UbotLift) -> None:
    r = task.rollout(STRAIGHT, np.random.default_rng(0))
    assert r.failed and r.info["reached"] == 0.0
    assert abs(r.series["pitch"][-1]) > task.sim_params.fail_pitch
    assert not (np.abs(r.series["pitch"][:-1]) > task.sim_params.fail_pitch).any()
    assert r.series["failure"][-1] == 1
    dt, n = 1.0 / task.params.record_hz, len(r.series["t"])
    held = round(task.params.horizon * task.params.record_hz) - n
    assert held > 0
    assert r.terms["pitch"] == pytest.approx((np.sum(r.series["pitch"] ** 2) + held * r.series["pitch"][-1] ** 2) * dt)
    assert r.terms["power"] == pytest.approx((np.sum(r.series["power"]) + held * r.series["power"][-1]) * dt)
    # the rig holds the fallen robot still: no rate cost after the stop
    assert r.terms["pitch_rate"] == pytest.approx(np.sum(r.series["pitch_rate"] ** 2) * dt)
    assert r.terms["wheel_v"] == pytest.approx(np.sum(r.series["wheel_v"] ** 2) * dt)


def test_batch_equals_single_episodes(task: UbotLift) -> None:
    thetas = np.stack([INITIAL, STRAIGHT])
    batch = task.rollout_batch(thetas, [np.random.default_rng(3), np.random.default_rng(4)])
    for th, seed, b in zip(thetas, (3, 4), batch, strict=True):
        one = task.rollout(th, np.random.default_rng(seed))
        assert one.terms == b.terms
        np.testing.assert_array_equal(one.series["bottle"], b.series["bottle"])


def test_weights_are_the_thesis_Q_and_c() -> None:
    w = UbotLift.default_weights
    assert [w[k] for k in ("wheel_x", "wheel_v", "pitch", "pitch_rate", "height_error")] == [0.001, 0.001, 0.5, 0.5, 0.05]
    assert w["power"] == 0.01
    terms = dict.fromkeys(w, 1.0)
    assert total_cost(terms, w) == pytest.approx(1.062)


def test_goal_below_reach_and_bad_params_name_the_field() -> None:
    from varisk_cli.config import ConfigError, parse, resolve

    base = {"name": "x", "task": {"name": "ubot_lift"}, "algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": 1}]}}
    for params, field in (({"bottle": {"nope": 1}}, "task.params"), ({"horizon": -1.0}, "task.params.horizon"),
                          ({"bottle": {"radius": -1.0}}, "task.params")):
        with pytest.raises(ConfigError) as e:
            resolve(parse({**base, "task": {"name": "ubot_lift", "params": params}}))
        assert any(p.field.startswith(field) for p in e.value.problems), (params, [p.field for p in e.value.problems])
    task = build_task_from(base)
    assert 0.6 < task.goal_height < 0.8


def build_task_from(data: dict) -> UbotLift:
    from varisk_cli.config import parse, resolve
    from varisk_cli.factory import task_spec

    t = build_task(task_spec(resolve(parse(data))))
    assert isinstance(t, UbotLift)
    return t


def test_tiny_cli_run(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["run", str(ROOT / "configs" / "ubot_lift.yaml"), "algorithm.phases.0.trials=3",
                                   f"output.dir={tmp_path}", "algorithm.model.restarts=1"])
    assert res.exit_code == 0, res.output
    show = CliRunner().invoke(app, ["trials", str(tmp_path / "ubot-lift"), "--json"])
    assert show.exit_code == 0
    import json

    rows = json.loads(show.output)
    assert len(rows) == 3 and all(np.isfinite(r["cost"]) for r in rows)
    assert {"term_power", "term_height_error", "term_pitch"} <= set(rows[0])


def test_render_shows_the_lift_with_the_bottle(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    # from the folded lift (the shipped straight-line start falls most of the time)
    res = CliRunner().invoke(app, ["run", str(ROOT / "configs" / "ubot_lift.yaml"), "algorithm.phases.0.trials=1",
                                   "algorithm.theta0=[0.6, 2.2, 1.8, 1.6, 0.3, 0.3, 0.3]", f"output.dir={tmp_path}", "-q"])
    assert res.exit_code == 0, res.output
    png = tmp_path / "lift.png"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("VARISK_TEST_GL", "egl")}
    proc = subprocess.run([sys.executable, "-m", "varisk_cli", "render", str(tmp_path / "ubot-lift"), "--trial", "0",
                           "--out", str(png), "--frames", "4", "--json"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    if proc.returncode == 2 and "OpenGL" in proc.stderr:
        pytest.skip("no offscreen OpenGL here: " + " ".join(proc.stderr.split())[:300])
    assert proc.returncode == 0, proc.stderr
    import json

    out = json.loads(proc.stdout)
    assert out["matches"] and out["mjcf_matches"] and out["reached"]
    assert out["frame_times"][0] == 0.0 and out["frame_times"][-1] == pytest.approx(out["end_time"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_model_shows_the_liquid_inside_a_translucent_bottle(task: UbotLift) -> None:
    from varisk_cli.report.lift_film import render_model

    m = render_model(task)
    assert m.geom_rgba[m.geom("bottle").id][3] < 0.5  # translucent shell
    assert m.geom_rgba[m.geom("slosh").id][3] > 0.5 and m.geom_rgba[m.geom("liquid").id][3] > 0.5
