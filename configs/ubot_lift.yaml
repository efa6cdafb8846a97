# Dynamic heavy lifting with a sloshing bottle (thesis 5.3.1): RSSGD, κ = 0, η = 0.5, σ = 0.075,
# ε = 3.5σ, η/r̃ ∈ [0.01, 0.5], local VHGP critic fitted by nlopt's SLSQP (5.3.1), 30 trials, from a short smooth lift written down
# without simulating: the straight joint-space line to the goal pose, 0.3 s per segment (it reaches
# the goal in ~1 of 10 episodes; the others fall, as the thesis' start mostly failed). Cost eq.
# 5.16 term by term: Q = diag(0.001, 0.001, 0.5, 0.5, 0.05), c = 0.01. Then (5.3.2) the energy-
# and translation-averse contexts are `varisk reselect --local --weight ...` (eq. 5.17): see
# experiments/ubot_heavy_lifting/README.md.
#   varisk run configs/ubot_lift.yaml
name: ubot-lift
seed: 0
task: {name: ubot_lift, params: {horizon: 6.0, record_hz: 100.0, goal_speed: 0.05}}
policy: {kind: lift_spline}
cost:
  weights: {wheel_x: 0.001, wheel_v: 0.001, pitch: 0.5, pitch_rate: 0.5, height_error: 0.05, power: 0.01}
algorithm:
  name: rssgd
  model: {kind: vhgp, restarts: 10, optimizer: slsqp}
  eta: 0.5
  sigma: 0.075
  epsilon_factor: 3.5
  step_range: [0.01, 0.5]
  kappa: 0.0
  theta0: [0.8567, 1.3033, 1.9033, 0.8267, 0.3, 0.3, 0.3]
  phases:
    - {criterion: rssgd, trials: 30}
evaluation: {kappas: [], repeats: 0}
