"""A command for the `command` task tests: how it answers is chosen per trial.

``python fake_sim.py MODE [MODE ...]``: trial i behaves as MODE[i mod len], evaluation rollouts
(trial null) as ``ok``. Modes: ok (cost from the seed), failed (a failed episode with a cost),
exit (status 3), signal (kills itself), sleep (outlives any short timeout), garbage, array,
missing, unknown, nan, string, hugeint, deep, big (megabytes on stdout and stderr, then a good answer), bigexit
(megabytes on stderr, then status 1); for the process tests, each writes its pid (and its
child's) as a file into $FAKE_SIM_PIDS: pid (then sleeps), spawn (starts a sleeping child, then
sleeps), leave (starts a sleeping child, then answers and exits).
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
import time


def main() -> int:
    request = json.loads(sys.stdin.readline())
    modes = sys.argv[1:] or ["ok"]
    trial = request["trial"]
    mode = "ok" if trial is None else modes[trial % len(modes)]
    x = float(request["theta"]["x"])
    cost = (x - 0.3) ** 2 + 0.1 * random.Random(request["seed"]).gauss(0.0, 1.0)  # no numpy: starts fast
    print(f"fake_sim trial {trial} mode {mode}", file=sys.stderr)
    print("simulator log line on stdout")
    if mode == "ok":
        print(json.dumps({"cost": cost, "info": {"mode": mode, "env_trial": os.environ["VARISK_TRIAL"],
                                                 "env_seed": os.environ["VARISK_SEED"], "cwd": os.getcwd(),
                                                 "horizon": request["horizon"]}}))
    elif mode == "failed":
        print(json.dumps({"cost": cost, "failed": True}))
    elif mode == "exit":
        print("boom: the rig tipped over", file=sys.stderr)
        return 3
    elif mode == "signal":
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    elif mode == "sleep":
        sys.stderr.flush()
        time.sleep(60)
    elif mode == "garbage":
        print("cost = 1.5")
    elif mode == "array":
        print("[1.0, 2.0]")
    elif mode == "missing":
        print(json.dumps({"energy": 1.0}))
    elif mode == "unknown":
        print(json.dumps({"cost": 1.0, "energy": 2.0}))
    elif mode == "nan":
        print('{"cost": NaN}')
    elif mode == "hugeint":
        print('{"cost": 1' + "0" * 400 + "}")
    elif mode == "deep":
        print("[" * 100_000 + "]" * 100_000)
    elif mode == "string":
        print(json.dumps({"cost": "1.0"}))
    elif mode == "big":
        sys.stderr.write("e" * 3_000_000 + "\n")
        sys.stdout.write("o" * 3_000_000 + "\n")
        print(json.dumps({"cost": cost}))
    elif mode == "bigexit":
        sys.stderr.write("e" * 3_000_000 + "\nthe last words\n")
        return 1
    elif mode in ("pid", "spawn", "leave"):
        import subprocess

        pids = [os.getpid()]
        if mode != "pid":  # a child of its own, in the command's process group
            pids.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]).pid)
        for pid in pids:
            with open(os.path.join(os.environ["FAKE_SIM_PIDS"], str(pid)), "w") as f:
                f.write(mode)
        if mode == "leave":  # answers and exits, its child still running
            print(json.dumps({"cost": cost}))
            return 0
        time.sleep(60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
