# The noisy pendulum of configs/pendulum_vbo.yaml simulated in another process (the `command`
# task): per trial varisk runs examples/pendulum_sim.py, sends it {trial, theta, seed, horizon}
# as one JSON line and reads the two cost terms back. The script draws the episode's noise from
# numpy.random.default_rng(seed), as the in-process task does, so this run's trials table equals
# pendulum_vbo's. Run it from the repository root (argv resolves from where `varisk run` starts).
name: pendulum-command
seed: 0
task:
  name: command
  params: {argv: [python, examples/pendulum_sim.py, --tau-mean, '4.0', --tau-sd, '0.3'],
           terms: [angle, effort], horizon: 3.5, timeout: 60}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 15}
    - {criterion: ei, trials: 25, xi: 1.0, epsilon: 0.2}
evaluation: {kappas: [-2.0, 0.0, 2.0], repeats: 10}
