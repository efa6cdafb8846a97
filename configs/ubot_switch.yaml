# Brace-or-recover switching of the uBot-5 (thesis 6.4, eqs. 6.2-6.3, Fig. 6.7): impacts of
# 10.5 ± 2.5 Ns, "from moderate (arm recovery succeeds) to very large (arm recovery fails)": from
# 8 Ns (fixed arms fail from ~8, the recovery policy recovers 16/16 up to 9.0 Ns) to 13 Ns (it
# recovers 0/16 from 10 Ns; 13 lies inside the bracing study's 14 ± 2 Ns). The robot infers the impact's
# magnitude I from its gyro (β = 0.3, threshold 1.0 rad/s) and braces with probability
# 1/(1 + e^{-50(I - θ)}); otherwise it runs the arm recovery policy, and braces late if that fails.
# θ = threshold ∈ [1, 2.5] rad/s (filtered first peaks here: ~1.0 rad/s at 8 Ns to ~2.0 at 14 Ns).
# Cost 6.3: 10 if braced or fell + 0.005·∫α̈² + 5·∫Σ_arm max(V·I, 0) (the energy delivered to the arm motors), T = 3.5 s. 50 random thresholds,
# the VHGP fitted on all of them, then the κ sweep of Fig. 6.7:
#   varisk run configs/ubot_switch.yaml
#   varisk reselect results/ubot-switch --kappa -0.5:2:11
# The branch policies here are explicit: λ = [13.25, 2.76, 14.91] (the risk-averse κ = 2 pick of
# configs/ubot_variable_risk.yaml seed 0 at 9.1 Ns on the engine before 2026-12-24, rounded; that run's
# pick is now [11.20, 2.71, 13.48], which recovers alike: experiments/ubot_switching) and stiffness 0.5. To run the policies of stored runs instead (resolved at validation, kept in the
# resolved config and the provenance):
#   varisk run configs/ubot_switch.yaml \
#     'task.params.recovery={run: results/ubot-variable-risk, selection: 0, kappa: 2}' \
#     'task.params.brace={run: results/ubot-brace, selection: 0, kappa: 2}'
# Measured in experiments/ubot_switching/README.md.
name: ubot-switch
seed: 0
task:
  name: ubot_switch
  params: {momentum: 10.5, momentum_spread: 2.5, horizon: 3.5, recovery: [13.25, 2.76, 14.91], brace: 0.5}
policy: {kind: scalar, bounds: {threshold: [1.0, 2.5]}}
cost: {weights: {outcome: 10.0, accel: 0.005, energy: 5.0, diverged: 100.0}}
algorithm:
  name: random
  phases:
    - {criterion: random, trials: 50}
evaluation: {kappas: [-0.5, 0.0, 2.0], repeats: 0}
