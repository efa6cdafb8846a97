# Risk-averse fall bracing of the uBot-5 (thesis 6.3, eq. 6.1, Figs. 6.3-6.4): a 14 ± 2 Ns
# pendulum strike no arm motion recovers from; the robot switches its LQR off, moves the arms to
# the brace configuration (hands on the floor ~1/4 s after the impact) and comes to rest in the
# 4-point posture. θ = stiffness ∈ [0, 1], linear in the arm PD gain (20-150 N·m/rad) and the
# drivers' maximum PWM (0.06-0.31); each trial draws its elbow cables' strengths
# (varisk_cli/sim/damage.py). Cost 6.1: 10 on damage + 0.1·∫α̈² + 5·∫Σ_arm max(V·I, 0) (the energy delivered to the arm motors), T = 2 s.
# RSSGD (Alg. 3), κ = 2, η = 0.7, σ = 0.05, ε = 4σ, η/r̃ ∈ [0.01, 0.5], 45 episodes from a low
# stiffness (θ0 = 0.1; the thesis does not give it), then 52 random policies; the end-of-run VHGP
# is fitted on all 97 (Fig. 6.4).
#   varisk run configs/ubot_brace.yaml
#   varisk reselect results/ubot-brace --kappa 0,2
# Measured over 3 seeds in experiments/ubot_bracing/README.md.
name: ubot-brace
seed: 0
task: {name: ubot_brace, params: {momentum: 14.0, momentum_spread: 2.0, horizon: 2.0}}
policy: {kind: scalar, bounds: {stiffness: [0.0, 1.0]}}
cost: {weights: {damage: 10.0, accel: 0.1, energy: 5.0, diverged: 100.0}}
algorithm:
  name: rssgd
  model: {kind: vhgp, restarts: 10}
  eta: 0.7
  sigma: 0.05
  epsilon_factor: 4.0
  step_range: [0.01, 0.5]
  kappa: 2.0
  theta0: [0.1]
  phases:
    - {criterion: rssgd, trials: 45}
    - {criterion: random, trials: 52}
evaluation: {kappas: [0.0, 2.0], repeats: 0}
