"""`varisk render`: replays a stored uBot-5 trial exactly and writes a filmstrip; clean exits otherwise."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app

from helpers import write_config

runner = CliRunner()


def _run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


@pytest.fixture(scope="module")
def ubot_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("render")
    cfg = write_config(
        folder, name="ubot",
        task={"name": "ubot_impact", "params": {"momentum": 6.7, "horizon": 0.6}},
        policy={"kind": "spline", "bounds": {"alpha_shoulder": [-1.5, 1.5], "alpha_elbow": [-1.0, 1.0],
                                             "t_wp": [0.05, 1.0], "t_f": [0.1, 1.5]}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 2}]},
    )
    code, out = _run("run", str(cfg), "-q")
    assert code == 0, out
    return folder / "results" / "ubot"


def test_render_replays_the_stored_trial_and_writes_png_and_gif(ubot_run: Path, tmp_path: Path) -> None:
    # a fresh process: MUJOCO_GL only counts before mujoco is first imported, which other tests do
    png = tmp_path / "strip.png"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("VARISK_TEST_GL", "egl")}
    proc = subprocess.run([sys.executable, "-m", "varisk_cli", "render", str(ubot_run), "--trial", "1", "--out", str(png),
                           "--frames", "3", "--duration", "0.4", "--gif", "--json"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    if proc.returncode == 2 and "OpenGL" in proc.stderr:
        pytest.skip("no offscreen OpenGL here: " + " ".join(proc.stderr.split())[:300])
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["matches"] and result["mjcf_matches"]
    assert result["replayed_cost"] == pytest.approx(result["stored_cost"], rel=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert Path(result["gif"]).read_bytes()[:4] == b"GIF8"
    assert len(result["frame_times"]) == 3 and result["frame_times"][0] == pytest.approx(-0.1)


def test_render_without_gl_is_a_clear_usage_error(ubot_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from varisk_cli.report import filmstrip

    def no_gl(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("an OpenGL platform library has not been loaded into this process")

    monkeypatch.setattr(filmstrip.mujoco, "Renderer", no_gl)
    code, out = _run("render", str(ubot_run), "--trial", "0", "--out", str(tmp_path / "x.png"), "--frames", "2")
    assert code == 2
    text = " ".join(out.split())
    assert "offscreen OpenGL" in text and "MUJOCO_GL=osmesa" in text and "libosmesa6" in text
    assert "Traceback" not in out and not (tmp_path / "x.png").exists()


def test_render_with_an_unknown_gl_backend_is_a_usage_error(ubot_run: Path) -> None:
    env = {**os.environ, "MUJOCO_GL": "no-such-gl"}
    proc = subprocess.run([sys.executable, "-m", "varisk_cli", "render", str(ubot_run), "--trial", "0"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    assert "MUJOCO_GL" in proc.stderr and "egl" in proc.stderr and "Traceback" not in proc.stderr


def test_render_refuses_runs_that_are_not_mujoco_tasks(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 2}]})
    assert _run("run", str(cfg), "-q")[0] == 0
    code, out = _run("render", str(tmp_path / "results" / "t"), "--trial", "0")
    assert code == 2 and "not a MuJoCo task" in out
    text = " ".join(out.split())  # every task that renders is named, the lift's too
    for task in ("ubot_impact", "ubot_variable_risk", "ubot_brace", "ubot_switch", "ubot_lift"):
        assert task in text


def test_render_rejects_a_trial_that_does_not_exist(ubot_run: Path) -> None:
    code, out = _run("render", str(ubot_run), "--trial", "7")
    assert code == 2 and "--trial" in out


@pytest.mark.parametrize("kind", ["impact", "variable_risk"])
def test_replay_reproduces_the_rollout_without_gl(kind: str) -> None:
    # a parameter set no other test uses, so the models and the LQR are built inside `replay`
    from varisk_cli.policies.exponential import ExponentialPower
    from varisk_cli.policies.spline import CubicSpline
    from varisk_cli.report.filmstrip import frame_times, replay
    from varisk_cli.seeding import rng_from_seed
    from varisk_cli.tasks.ubot_impact import ImpactParams, UbotImpact
    from varisk_cli.tasks.ubot_variable_risk import UbotVariableRisk, VariableRiskParams

    fresh: dict[str, Any] = {"horizon": 0.3, "sim": {"fail_pitch": 0.4499 if kind == "impact" else 0.4498}}
    if kind == "impact":
        task: Any = UbotImpact(ImpactParams(momentum=6.7, **fresh), CubicSpline(CubicSpline.default_bounds))
        theta = np.array([-0.5, 0.4, 0.25, 0.6])
    else:
        task = UbotVariableRisk(VariableRiskParams(momentum=7.0, **fresh), ExponentialPower(ExponentialPower.default_bounds))
        theta = np.array([9.0, 6.0, 8.0])
    rep = replay(task, theta, 1234)
    direct = task.rollout(theta, rng_from_seed(1234))
    assert rep.rollout.terms == direct.terms and rep.rollout.failed == direct.failed
    for k, v in direct.series.items():
        np.testing.assert_array_equal(rep.rollout.series[k], v, err_msg=k)
    assert np.all(np.diff(rep.times) > 0) and rep.qpos.shape == (len(rep.times), task_nq(task))
    times = frame_times(rep.rollout, 4, 0.2)
    assert times[0] == pytest.approx(rep.rollout.info["window_start"] - 0.1) and len(times) == 4


def task_nq(task: Any) -> int:
    from varisk_cli.sim.model import build_model

    return int(build_model(task.sim_params, task.mode).nq)
