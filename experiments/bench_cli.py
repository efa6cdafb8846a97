"""Benchmark of what a user of the CLI waits for (issue 25): start-up, a run, reselect, a report.

Every measurement runs `varisk` as a user would, in a subprocess with one BLAS thread, and prints
one JSON line: ``{"what", "dataset", "rep", "seconds" (wall), "cpu_seconds" (the child's user +
system CPU: on a loaded machine what the wall time would be on an idle core), ...}``, then one
``"summary"`` line per measurement with the minimum and median over ``--reps`` and the goal.

* ``help`` / ``version`` / ``complete``: `varisk --help`, `--version` and one bash completion
  request (``varisk re<TAB>``); goal ≤ 0.25 s.
* ``run_ubot``: `varisk run configs/ubot_variable_risk.yaml` end to end (45 trials, the VHGP
  fits, the selections and 40 evaluation rollouts) into a temporary folder; goal ≤ 10 s wall.
* ``reselect`` / ``reselect_weight``: `reselect --kappa -2:2:9` without and with
  ``--weight effort=10`` on a 500-trial random-search run of the noisy pendulum (made here by a
  cheap synthetic config: its end-of-run VHGP fit is what reselect rebuilds or warm-starts from);
  goal ≤ 5 s. Also on the uBot run (``--weight energy=10``).
* ``report``: `varisk report` of the uBot run and of the 500-trial run; goal ≤ 5 s.

``rep`` 0 is the first call after the run was made ("cold": the OS has just written the files, so
their pages are cached either way; every call is a fresh interpreter); later reps repeat it.

    python experiments/bench_cli.py [--reps 3] [--skip-ubot] [--trials 500] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"help": 0.25, "version": 0.25, "complete": 0.25, "run_ubot": 10.0, "reselect": 5.0,
         "reselect_weight": 5.0, "report": 5.0}

PENDULUM_500 = """name: pendulum-random-{n}
seed: 0
task: {{name: noisy_pendulum, params: {{tau_mean: 4.0, tau_sd: 0.3}}}}
policy: {{kind: bang_bang, bounds: {{t1: [0.0, 1.5], t2: [0.0, 1.5]}}}}
cost: {{weights: {{angle: 0.01, effort: 0.0001}}}}
algorithm:
  name: random
  phases:
    - {{criterion: random, trials: {n}}}
evaluation: {{kappas: [0.0], repeats: 0}}
"""


def _env() -> dict[str, str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return env


def _varisk(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float, str]:
    """(wall seconds, child CPU seconds, stdout + stderr) of one `varisk ARGS` in a subprocess."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([shutil.which("varisk") or "varisk", *args], capture_output=True, text=True,
                         env={**_env(), **(env or {})}, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if res.returncode != 0:
        raise RuntimeError(f"varisk {' '.join(args)} exited {res.returncode}:\n{res.stdout}\n{res.stderr}")
    return wall, cpu, res.stdout + res.stderr


def _measure(what: str, dataset: str, args: list[str], reps: int, env: dict[str, str] | None = None,
             **extra: object) -> str:
    walls, cpus, out = [], [], ""
    for rep in range(reps):
        wall, cpu, out = _varisk(args, env)
        walls.append(wall)
        cpus.append(cpu)
        _emit(what=what, dataset=dataset, rep=rep, seconds=round(wall, 3), cpu_seconds=round(cpu, 3), **extra)
    _emit(what="summary", of=what, dataset=dataset, reps=reps, goal_seconds=GOALS.get(what),
          seconds_min=round(min(walls), 3), seconds_median=round(statistics.median(walls), 3),
          cpu_seconds_min=round(min(cpus), 3), cpu_seconds_median=round(statistics.median(cpus), 3),
          load_average=round(os.getloadavg()[0], 2), **extra)
    return out


def _emit(**fields: object) -> None:
    print(json.dumps(fields), flush=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--trials", type=int, default=500, help="trials of the synthetic run reselect is timed on")
    ap.add_argument("--skip-ubot", action="store_true", help="leave out the 45-trial uBot run (and its reselect/report)")
    ap.add_argument("--only-startup", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="make the runs here and keep them")
    args = ap.parse_args(argv)

    _measure("help", "-", ["--help"], args.reps * 3)
    _measure("version", "-", ["--version"], args.reps * 3)
    _measure("complete", "-", [], args.reps * 3,
             env={"_VARISK_COMPLETE": "complete_bash", "COMP_WORDS": "varisk re", "COMP_CWORD": "1"})
    if args.only_startup:
        return
    work = Path(tempfile.mkdtemp(prefix="bench_cli_")) if args.keep is None else args.keep
    work.mkdir(parents=True, exist_ok=True)
    try:
        cfg = work / "pendulum_random.yaml"
        cfg.write_text(PENDULUM_500.format(n=args.trials))
        syn = work / f"pendulum-random-{args.trials}"
        wall, cpu, _ = _varisk(["run", str(cfg), "--out", str(syn), "-q", "--force"])
        _emit(what="make_run", dataset=f"pendulum_random_{args.trials}", seconds=round(wall, 3),
              cpu_seconds=round(cpu, 3), note="random search + the end-of-run VHGP fit (cold, 10 restarts)")
        runs = [(f"pendulum_random_{args.trials}", syn, "effort")]
        if not args.skip_ubot:
            ubot = work / "ubot-variable-risk"
            out = _measure("run_ubot", "ubot_variable_risk_45", ["run", str(ROOT / "configs/ubot_variable_risk.yaml"),
                                                                "--out", str(ubot), "--force"], max(1, args.reps - 1))
            _emit(what="run_ubot_output_tail", text=out[-600:])
            runs.append(("ubot_variable_risk_45", ubot, "energy"))
        for name, run, term in runs:
            _measure("reselect", name, ["reselect", str(run), "--kappa", "-2:2:9", "--json"], args.reps)
            _measure("reselect_weight", name, ["reselect", str(run), "--kappa", "-2:2:9", "--weight", f"{term}=10",
                                               "--json"], args.reps, weight=f"{term}=10")
            _measure("report", name, ["report", str(run), "--json", "--out", str(work / f"report-{name}")], args.reps)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
