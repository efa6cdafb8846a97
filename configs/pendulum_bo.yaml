# BO (homoscedastic GP, Alg. 1) on the noisy pendulum with VBO's budget and schedule
# (configs/pendulum_vbo.yaml): 15 random trials, then 25 EI trials (ξ = 1.0, ε = 0.2), N = 40.
# A baseline of the algorithm comparison (experiments/pendulum_comparison).
name: pendulum-bo
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: bo
  model: {kind: gp, restarts: 10}
  phases:
    - {criterion: random, trials: 15}
    - {criterion: ei, trials: 25, xi: 1.0, epsilon: 0.2}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 0}
