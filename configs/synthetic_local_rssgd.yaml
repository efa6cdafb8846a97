# RSSGD on the 1-D problem of thesis Fig. 5.1(b): risk-averse descent (κ = 2) of the upper
# confidence bound F = J + κ r with a local VHGP critic, N = 50 trials, η = 0.5, σ = 0.075,
# ε = 3.5σ (5.3). The thesis does not give the initial policy; we start at x = 0.9, to the right of
# both minima, so the descent meets the high-variance minimum (x ≈ 0.70) first; the true
# F = f + 2r has a single minimum, at x ≈ 0.30. Seed 0 is still at x ≈ 0.76 after 50 trials
# (measured), descending. Then offline local selection (Alg. 4,
# Fig. 5.1(c)) around the lowest-cost trial:
#   varisk run configs/synthetic_local_rssgd.yaml
#   varisk reselect results/synthetic-local-rssgd --kappa -2,0,2 --local --center best --radius 0.2
name: synthetic-local-rssgd
seed: 0
task: {name: synthetic_local}
policy: {kind: scalar, bounds: {x: [0.0, 1.0]}}
cost: {weights: {cost: 1.0}}
algorithm:
  name: rssgd
  model: {kind: vhgp, restarts: 10}
  eta: 0.5
  sigma: 0.075
  epsilon_factor: 3.5
  kappa: 2.0
  theta0: [0.9]
  phases:
    - {criterion: rssgd, trials: 50}
