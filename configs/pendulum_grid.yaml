# Ground truth for the noisy pendulum (thesis 4.4.2, Figure 4.4a): a 20 x 20 grid over the
# bang-bang switching times, each policy evaluated 100 times (N = 40000).
name: pendulum-grid
seed: 0
task: {name: noisy_pendulum, params: {tau_mean: 4.0, tau_sd: 0.3}}
policy: {kind: bang_bang, bounds: {t1: [0.0, 1.5], t2: [0.0, 1.5]}}
cost: {weights: {angle: 0.01, effort: 0.0001}}
algorithm:
  name: grid
  phases:
    - {criterion: grid, trials: 40000, points: 20, repeats: 100}
# 40,000 rollouts: keep the term integrals, flags and seeds of every rollout but not its 350-sample
# time series (that would be ~650 MB); any rollout is replayed exactly from its stored seed.
# Large shards amortise the index rewrite. Measured: 21 s wall on 2 shared cores.
output: {series: false, shard_size: 1000}
