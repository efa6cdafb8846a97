# Uniform random search on the noisy pendulum, N = 40 trials. The floor of the algorithm
# comparison (experiments/pendulum_comparison): θ*(κ) is selected by CB(κ) on a VHGP fitted to
# these trials, so this measures what the model alone gets from unguided data.
name: pendulum-random
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: random
  phases:
    - {criterion: random, trials: 40}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 0}
