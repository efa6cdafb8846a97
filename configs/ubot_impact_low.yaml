# uBot-5 impact recovery, low impact (thesis 3.3-3.4): a 5.6 Ns pendulum strike, symmetric
# cubic-spline arm motions θ = [alpha_shoulder, alpha_elbow, t_wp, t_f] under constraints 3.6-3.9,
# cost 3.10 (g = 0.001, 0.005 after a failure). Bayesian optimisation of the expected cost with a
# MAP GP (log-length-scale prior N(0, 3²), 30 restarts) and EI (ξ = 0.1·σ_f; the thesis ran 40
# optimiser restarts, varisk its screened search, see docs/architecture.md): 30
# trials in all, the first 10 random (the thesis does not give N0). At the end BO picks a greedy
# policy by probability of improvement (eq. 3.11). Fixed arms: θ = [0, 0, 0.5, 1.0].
#   varisk run configs/ubot_impact_low.yaml
#   varisk evaluate results/ubot-impact-low --theta <learned> --theta 0,0,0.5,1.0 --repeats 10
# The momentum varies little from trial to trial (normal, s.d. 0.1 Ns: the thesis' pendulum "varied
# very little", 3.4.2; its ± is the video estimate's measurement error); the balancing sway's phase
# at impact is the source of variance. task.params.momentum_spread adds a uniform ± draw.
name: ubot-impact-low
seed: 0
task: {name: ubot_impact, params: {momentum: 5.6}}
policy:
  kind: spline
  bounds: {alpha_shoulder: [-1.5, 1.5], alpha_elbow: [-1.0, 1.0], t_wp: [0.05, 1.0], t_f: [0.1, 1.5]}
cost: {weights: {wheel: 1.0, energy: 0.001, energy_failed: 0.004, diverged: 100.0}}
algorithm:
  name: bo
  model: {kind: gp, restarts: 30}
  phases:
    - {criterion: random, trials: 10}
    - {criterion: ei, trials: 20, xi: 0.1}
