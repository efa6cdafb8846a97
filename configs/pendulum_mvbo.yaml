# Replicate-based mean–variance BO (RAHBO style) on the noisy pendulum, N = 40 rollouts: every θ
# is run r = 5 times, so 3 random θ (15 rollouts) and 5 acquisition θ (25 rollouts) — the same
# 15 + 25 split as VBO, but 8 distinct policies instead of 40. α = 1 (E + V), β = 2.
# A baseline of the algorithm comparison (experiments/pendulum_comparison).
name: pendulum-mvbo
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: mvbo
  model: {kind: gp, restarts: 10}
  repeats: 5
  alpha: 1.0
  beta: 2.0
  phases:
    - {criterion: random, trials: 15}
    - {criterion: mv, trials: 25}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 0}
