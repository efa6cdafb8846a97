# RSSGD (Alg. 3) on the noisy pendulum, N = 40 trials from the centre of the box, risk-neutral
# descent (κ = 0) with the thesis' 5.3 settings (η = 0.5, σ = 0.075, ε = 3.5σ in the unit box).
# A baseline of the algorithm comparison (experiments/pendulum_comparison), where θ*(κ) is
# selected offline from its trials.
name: pendulum-rssgd
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: rssgd
  model: {kind: vhgp, restarts: 10}
  eta: 0.5
  sigma: 0.075
  epsilon_factor: 3.5
  kappa: 0.0
  phases:
    - {criterion: rssgd, trials: 40}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 0}
