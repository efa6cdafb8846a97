"""Peak memory of a large evaluation (issue 26, item 7): ``repeats`` new rollouts of one pendulum
policy, stored with their series, through `varisk_cli.offline.evaluate_thetas`. The rollouts'
series go to the evaluation file batch by batch, so the peak resident set should not grow with
``repeats`` (before: ~15 KB per rollout held until the end, ≈ 4.5 GB for 300 000).

Prints one JSON line: repeats, peak RSS (MiB, ru_maxrss) before and after the evaluation, the
evaluation file's size, CPU seconds.

    OMP_NUM_THREADS=1 nice -n 10 python experiments/bench_eval_memory.py --repeats 100000

Measured (2 shared cores): 100 000 repeats → peak RSS 242 MiB (190 MiB before the evaluation:
the imports and the tiny run), a 1.42 GiB file, 202 s CPU. 10 000 repeats: 228 MiB here, 341 MiB
with the code before (all rollouts held), which grows ~15 KB per rollout.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=100_000)
    ap.add_argument("--trials", type=int, default=4, help="trials of the tiny run the evaluation is stored in")
    args = ap.parse_args()

    import numpy as np

    from varisk_cli.config import load_config
    from varisk_cli.executors import SerialExecutor
    from varisk_cli.offline import evaluate_thetas
    from varisk_cli.runner import execute
    from varisk_cli.store.run import RunStore

    repo = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config(repo / "configs" / "pendulum_random.yaml",
                          [f"algorithm.phases.0.trials={args.trials}", f"output.dir={tmp}", "evaluation.kappas=[]"])
        run = execute(cfg, Path(tmp) / cfg.name).run_dir
        store = RunStore.open(run)
        before = peak_mib()
        t0 = time.process_time()
        eid = evaluate_thetas(store, np.array([[0.5, 0.7]]), ["θ0"], repeats=args.repeats, executor=SerialExecutor())
        secs = time.process_time() - t0
        after = peak_mib()
        size = (run / "evaluations" / f"eval_{eid:06d}.h5").stat().st_size
        ev = RunStore.open(run).evaluation(eid)
        print(json.dumps({"repeats": args.repeats, "peak_rss_mib_before": round(before, 1),
                          "peak_rss_mib_after": round(after, 1), "eval_file_mib": round(size / 2**20, 1),
                          "cpu_s": round(secs, 1), "mean": float(ev["mean"][0])}))


if __name__ == "__main__":
    main()
