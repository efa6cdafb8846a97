# Quickstart: VBO on the 1-D problem of thesis Fig. 4.3 (two minima of equal expected cost, one
# low-variance at x = 0.25, one high-variance at x = 0.75). Runs in well under a minute.
#   varisk run configs/quickstart.yaml
#   varisk report results/quickstart
#   varisk reselect results/quickstart --kappa -1.5,1.5
name: quickstart
seed: 0
task: {name: synthetic_two_minima}
policy: {kind: scalar, bounds: {x: [0.0, 1.0]}}
cost: {weights: {cost: 1.0}}
algorithm:
  name: random
  phases:
    - {criterion: random, trials: 20}
