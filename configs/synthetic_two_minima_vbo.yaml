# VBO on the 1-D two-minima problem of thesis Fig. 4.3(c-d): N0 = 10 random trials, then 10 EI
# trials (ξ = 1.0, ε = 0.25) with the VHGP; CB(κ = -1.5) picks the risk-seeking (high-variance,
# x = 0.75) and CB(κ = 1.5) the risk-averse (low-variance, x = 0.25) minimum. Same seed as
# synthetic_two_minima_bo.yaml gives the same 10 random trials.
#   varisk run configs/synthetic_two_minima_vbo.yaml
#   varisk reselect results/synthetic-two-minima-vbo --kappa -1.5,1.5
name: synthetic-two-minima-vbo
seed: 0
task: {name: synthetic_two_minima}
policy: {kind: scalar, bounds: {x: [0.0, 1.0]}}
cost: {weights: {cost: 1.0}}
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 10}
    - {criterion: ei, trials: 10, xi: 1.0, epsilon: 0.25}
evaluation: {kappas: [-1.5, 0.0, 1.5], repeats: 0}
