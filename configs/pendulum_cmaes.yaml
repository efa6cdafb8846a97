# CMA-ES on the noisy pendulum, N = 40 trials: cma's default population (λ = 6 in 2-D, so six
# full generations and four members of a seventh), σ0 = 0.3 in the unit box, mean at the centre.
# A baseline of the algorithm comparison (experiments/pendulum_comparison).
name: pendulum-cmaes
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: cmaes
  sigma0: 0.3
  phases:
    - {criterion: cmaes, trials: 40}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 0}
