# VBO on the noisy pendulum (thesis 4.4.2, Figures 4.4b and 4.5): 15 random trials, then 25 EI
# trials (xi = 1.0, epsilon = 0.2); risk-seeking / neutral / averse policies picked with
# CB(kappa) = E[J] + kappa * s and evaluated 10 times each.
name: pendulum-vbo
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 15}
    - {criterion: ei, trials: 25, xi: 1.0, epsilon: 0.2}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 10}
