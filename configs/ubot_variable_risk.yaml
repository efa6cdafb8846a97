# Variable-risk impact recovery of the uBot-5 (thesis 4.4.3, Figures 4.6-4.7): a 9.1 Ns pendulum
# strike (s.d. 0.1 Ns trial to trial) the wheel LQR alone cannot absorb. 9.1 Ns stands for the
# thesis' 9.9 ± 0.8 Ns at the lower bound of its stated measurement error: the simulated arms move
# the survivable impact by only 1.26-1.41x (experiments/ubot_calibration), so at 9.9 Ns few arm
# policies recover and the VHGP sees them as noise, while at 9.1 the policy space has 4.4.3's
# structure (a wide reliable region, gambles, certain failures). The thesis' 9.9 Ns stays runnable:
#   varisk run configs/ubot_variable_risk.yaml task.params.momentum=9.9
# Exponential arm power τ_i(t) = exp(-λ_i t),
# θ = [lam_left, lam_right, lam_lateral] ∈ [1, 15]³ with λ_left >= λ_right, retraction once every
# τ_i < 0.25; cost 4.43 (energy/10 + 5 on failure). VBO: 15 random trials, 15 EI trials (ξ = 1.0,
# ε = 0.2) and 15 randomised-CB trials (κ ~ N(0, 1)), N = 45; then the CB policies for
# κ = 2, 0, -1.5, -2 are evaluated 10 times each.
#   varisk run configs/ubot_variable_risk.yaml
#   varisk report results/ubot-variable-risk
# Measured over 5 seeds (and 9.9 Ns over 3) in experiments/ubot_variable_risk/README.md.
name: ubot-variable-risk
seed: 0
task: {name: ubot_variable_risk, params: {momentum: 9.1}}
policy:
  kind: exponential
  bounds: {lam_left: [1.0, 15.0], lam_right: [1.0, 15.0], lam_lateral: [1.0, 15.0]}
  settings: {retract_below: 0.25}
cost: {weights: {energy: 0.1, failure: 5.0, diverged: 100.0}}
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 15}
    - {criterion: ei, trials: 15, xi: 1.0, epsilon: 0.2}
    - {criterion: rcb, trials: 15, kappa_sd: 1.0}
evaluation: {kappas: [2.0, 0.0, -1.5, -2.0], repeats: 10}
