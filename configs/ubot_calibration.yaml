# Joint calibration of the simulated uBot-5 (experiments/ubot_calibration): CMA-ES over the few
# parameters the thesis and the datasheets leave free, each inside its physical range
# (varisk_cli/sim/calibration.py: FREE), against every fact at once (TARGETS; the heavy lift's
# held poses among them since the LQR's wheel scale was re-identified with it; since issue 24 at
# the impacts the thesis' measurement errors allow: the high impact 7.7 Ns, the 4.4.3 impact
# 9.1 Ns). One trial = one candidate parameter set; its terms are the total loss and each fact's
# measured fraction, over fixed seeds (common random numbers). About 40 s a trial on 2 cores with
# the old facts; 54 s wall (16 s CPU) on the loaded machine with the restated ones, which add the
# fixed-arm grid and the gamble window. Starts from the current defaults
# (experiments/ubot_calibration/README.md: the stored run).
#   varisk run configs/ubot_calibration.yaml
name: ubot-calibration
seed: 0
task:
  name: python
  params:
    function: "varisk_cli.sim.calibration:objective"
    terms: [loss, fixed_5.6, fixed_high, forward_falls, arms_high, fixed_vr, best_vr, gamble_vr, failures_cost_more, arms_14,
            lift_hold]
    kwargs: {n_fixed: 12, n_policy: 5, seed: 0, horizon: 4.1}
policy:
  kind: scalar
  bounds:
    wheel_gear: [50.0, 100.0]
    wheel_motor_resistance: [0.3, 2.0]
    arm_mass: [1.5, 2.5]
    arm_motor_resistance: [0.5, 2.0]
    lqr_wheel_scale: [0.05, 1.0]
    impact_height: [0.40, 0.50]
cost: {weights: {loss: 1.0}}
algorithm:
  name: cmaes
  sigma0: 0.15
  popsize: 8
  theta0: [91.7, 0.866, 2.41, 0.502, 1.0, 0.407]
  phases:
    - {criterion: cmaes, trials: 24}
evaluation: {kappas: [], repeats: 0}
