# BO on the 1-D two-minima problem of thesis Fig. 4.3(b): N0 = 10 random trials, then 10 EI trials
# (ξ = 1.0, ε = 0.25) with a homoscedastic GP. Same seed as synthetic_two_minima_vbo.yaml gives the
# same 10 random trials (both algorithms draw the random phase from the same proposal streams).
# The GP's predictive sd is the same everywhere up to the epistemic part, so CB(κ = ±1.5) cannot
# tell the low-variance minimum (x = 0.25) from the high-variance one (x = 0.75).
#   varisk run configs/synthetic_two_minima_bo.yaml
#   varisk reselect results/synthetic-two-minima-bo --kappa -1.5,1.5
name: synthetic-two-minima-bo
seed: 0
task: {name: synthetic_two_minima}
policy: {kind: scalar, bounds: {x: [0.0, 1.0]}}
cost: {weights: {cost: 1.0}}
algorithm:
  name: bo
  model: {kind: gp, restarts: 10}
  phases:
    - {criterion: random, trials: 10}
    - {criterion: ei, trials: 10, xi: 1.0, epsilon: 0.25}
evaluation: {kappas: [-1.5, 0.0, 1.5], repeats: 0}
