# Quickstart: VBO on the 1-D problem of thesis Fig. 4.3 — two minima of equal expected cost, one
# with low variance (x = 0.25) and one with high variance (x = 0.75). Under a minute.
#   varisk run configs/quickstart.yaml
#   varisk report results/quickstart
#   varisk reselect results/quickstart --kappa -1.5,1.5
name: quickstart
seed: 0
task: {name: synthetic_two_minima}
policy: {kind: scalar, bounds: {x: [0.0, 1.0]}}
cost: {weights: {cost: 1.0}}
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 10}
    - {criterion: ei, trials: 20, xi: 1.0, epsilon: 0.25}
evaluation: {kappas: [-1.5, 0.0, 1.5], repeats: 20}
