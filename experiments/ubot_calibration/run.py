"""Verification of the jointly calibrated uBot-5 against every thesis fact (issue: arms that matter).

The calibration itself is a varisk run: ``varisk run configs/ubot_calibration.yaml`` (CMA-ES over
the identified parameters of `varisk_cli.sim.calibration.FREE`, each inside its physical range,
minimising the summed distance of every fact to its target; 12-16 seeded impacts per fact). The
chosen values are the defaults of `varisk_cli.sim.params.UbotParams`. This script re-measures every
fact on those defaults with fresh, larger samples (``--episodes`` per fact and policy, ≥ 50), the
direction of the fixed-arm falls, the bob contact duration, the eq. 3.10 cost magnitudes of fixed
arms at 5.6 Ns, and — from the calibration run's stored trials, when given — the sensitivity of
every fact to every identified parameter (least-squares slopes over the CMA-ES candidates, per
unit of each parameter's range). Prints markdown tables and one JSON line.

    python experiments/ubot_calibration/run.py --episodes 50 [--run results/ubot-calibration]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import mujoco
import numpy as np

from varisk_cli.sim import UbotParams
from varisk_cli.sim.calibration import (
    EXPONENTIALS,
    FIXED_GRID,
    FREE,
    HIGH_IMPACT,
    SPLINES,
    TARGETS,
    VR_IMPACT,
    WINDOW,
    measure,
)
from varisk_cli.sim.model import build_model, initial_state, release_angle


def contact_duration(p: UbotParams, momentum: float) -> float:
    """Duration (s) of the first bob-torso contact, robot unactuated (it barely moves in 0.1 s)."""
    m = build_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, initial_state(m, p, release_angle(p, momentum)), mujoco.mjtState.mjSTATE_FULLPHYSICS)
    bob, torso = m.geom("bob").id, m.geom("torso").id
    start = None
    while d.time < 1.5:
        mujoco.mj_step(m, d)
        touching = any({c.geom1, c.geom2} == {bob, torso} for c in d.contact[: d.ncon])
        if touching and start is None:
            start = d.time
        if start is not None and not touching:
            return d.time - start
    return float("nan")


def cost_magnitudes(n: int, seed: int) -> dict[str, float]:
    """Eq. 3.10 terms of fixed arms at 5.6 Ns through the ``ubot_impact`` task (the thesis: 1554.59 in
    all, energy 194.03 J of which the cost counts 0.001×)."""
    from varisk_cli.policies.spline import CubicSpline
    from varisk_cli.tasks.ubot_impact import ImpactParams, UbotImpact

    task = UbotImpact(ImpactParams(momentum=5.6, fixed_arms=True), CubicSpline(CubicSpline.default_bounds))
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, 310]).spawn(n)]
    outs = task.rollout_batch(np.tile([0.0, 0.0, 0.5, 1.0], (n, 1)), rngs)
    wheel = np.array([o.terms["wheel"] for o in outs])
    energy = np.array([o.terms["energy"] for o in outs])
    cost = wheel + 0.001 * energy
    return {"cost_mean": float(cost.mean()), "wheel_mean": float(wheel.mean()), "energy_J_mean": float(energy.mean()),
            "energy_share": float((0.001 * energy / cost).mean())}


def sensitivities(run: Path) -> tuple[list[str], list[str], np.ndarray, dict[str, float], float] | None:
    """Slopes d(fact)/d(parameter / its range) fitted over the calibration run's candidates."""
    import h5py

    path = run / "run.h5"
    if not path.exists():
        return None
    with h5py.File(path, "r") as f:
        theta = f["trials/theta"][()]
        names = [str(n) for n in f["trials/theta"].attrs["names"]]
        terms = f["trials/terms"][()]
        term_names = [str(n) for n in f["trials/terms"].attrs["names"]]
    ok = np.all(np.isfinite(terms), axis=1)
    theta, terms = theta[ok], terms[ok]
    if len(theta) < len(names) + 2:
        return None
    lo = np.array([FREE[n].low for n in names])
    hi = np.array([FREE[n].high for n in names])
    x = (theta - lo) / (hi - lo)
    design = np.column_stack([np.ones(len(x)), x - x.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(design, terms, rcond=None)
    best = int(np.argmin(terms[:, term_names.index("loss")]))
    return names, term_names, coef[1:], dict(zip(names, theta[best].tolist(), strict=True)), float(
        terms[best, term_names.index("loss")])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=50, help="seeded impacts per fact and per policy (>= 50)")
    ap.add_argument("--seed", type=int, default=1, help="root seed of the verification (the calibration used 0)")
    ap.add_argument("--run", type=Path, default=Path("results/ubot-calibration"), help="the calibration run")
    args = ap.parse_args()
    t0 = time.time()
    p = UbotParams()
    m = measure(p, n_fixed=args.episodes, n_policy=args.episodes, seed=args.seed)
    print(f"Facts on the default parameters, {args.episodes} seeded impacts per fact and policy (seed {args.seed}):\n")
    print("| fact (thesis) | target | measured | met |")
    print("|---|---|---|---|")
    half_ok = 5.7 <= m["fixed_half"] <= 7.7
    print(f"| the fixed arms' 50 % point lies inside the high impact's 6.7 ± 1.0 Ns (3.3.2, 3.4.2) | 5.7–7.7 Ns "
          f"| {m['fixed_half']:.2f} Ns | {'yes' if half_ok else 'no'} |")
    for k, t in TARGETS.items():
        target = f"{t.low:.0%}" if t.low == t.high else f"{t.low:.0%}–{t.high:.0%}"
        extra = ""
        if k == "failures_cost_more":
            extra = f" (cheapest failure {m['failure_cost_min']:.2f}, dearest recovery {m['recovery_cost_max']:.2f})"
        print(f"| {t.doc} | {target} | {m[k]:.0%}{extra} | {'yes' if t.loss(m[k]) == 0 else 'no'} |")
    momenta = (5.6, HIGH_IMPACT, VR_IMPACT, 14.0)
    contact = {mom: 1000.0 * contact_duration(p, mom) for mom in momenta}
    ok = all(40.0 <= c <= 80.0 for c in contact.values())
    print(f"| contact duration (3.3.2) | 40–80 ms | {', '.join(f'{c:.0f}' for c in contact.values())} ms "
          f"at {'/'.join(f'{x:g}' for x in momenta)} Ns | {'yes' if ok else 'no'} |")
    print("\nFixed arms recovered, by momentum: " + ", ".join(f"{x:g} Ns {m[f'fixed_curve_{x:g}']:.0%}"
                                                         for x in FIXED_GRID) + ".")
    gamble = (list(EXPONENTIALS) + list(WINDOW))[int(m["gamble_vr_policy"])]
    print(f"\nGamble at {VR_IMPACT:g} Ns: λ = {list(gamble)} recovers {m['gamble_vr']:.0%} (the listed policies' "
          f"nearest: {m['gamble_vr_listed']:.0%}).")
    print(f"\nBest exponential policy at {VR_IMPACT:g} Ns: λ = {list(EXPONENTIALS[int(m['best_vr_policy'])])}; "
          f"arm responses tried at {HIGH_IMPACT:g} Ns: {[list(s) for s in SPLINES]}.")
    mag = cost_magnitudes(10, args.seed)
    print(f"\nEq. 3.10, fixed arms at 5.6 Ns (10 impacts): cost {mag['cost_mean']:.0f} (thesis 1554.59), of which "
          f"energy 0.001 × {mag['energy_J_mean']:.0f} J = {100 * mag['energy_share']:.2f} % "
          f"(thesis 0.001 × 194.03 J = 0.01 %).")
    sens = sensitivities(args.run)
    if sens is not None:
        names, term_names, coef, best, loss = sens
        print(f"\nCalibration run {args.run}: best candidate (loss {loss:.3f}): "
              + ", ".join(f"{k} = {v:.4g}" for k, v in best.items()))
        print("\nSensitivity: change of each measured fraction per full range of each parameter "
              "(least squares over the CMA-ES candidates):\n")
        print("| parameter (range) | " + " | ".join(term_names) + " |")
        print("|---|" + "---|" * len(term_names))
        for i, n in enumerate(names):
            print(f"| {n} ({FREE[n].low:g}–{FREE[n].high:g}) | " + " | ".join(f"{c:+.2f}" for c in coef[i]) + " |")
    print(json.dumps({"facts": m, "contact_ms": contact, "cost_3_10": mag, "episodes": args.episodes,
                      "seed": args.seed, "wall_s": round(time.time() - t0, 1)}))


if __name__ == "__main__":
    main()
