# Your own task: VBO with the risk-seeking phase set (issue 28, experiments/risk_seeking/README.md).
# The function, its terms and the policy's bounds are given on the command line; the ones below are
# placeholders that are replaced before anything is checked:
#   varisk validate configs/user_template.yaml task.params.function=mypkg.mymod:cost \
#       'policy.bounds={x: [0, 1], y: [0, 1]}'
#   varisk run configs/user_template.yaml task.params.function=mypkg.mymod:cost \
#       'policy.bounds={x: [0, 1], y: [0, 1]}' name=my-task
# fn(theta: dict, rng) -> float (or {term: float} with task.params.terms=[...] and cost.weights).
# The thesis' own configs (configs/pendulum_vbo.yaml, ...) keep the thesis' protocol.
name: user-task
seed: 0
task:
  name: python
  params: {function: "mypackage.mymodule:cost", terms: [cost]}
policy: {kind: scalar, bounds: {x: [0.0, 1.0], y: [0.0, 1.0]}}
# Phases (experiments/risk_seeking/README.md): uniform trials, a few EI trials for the mean, then
# variable-risk Thompson sampling (vrts: kappa ~ N(0, 1.5^2) and one joint posterior draw of the
# mean and the log noise per trial) and replicates of the policies whose spread is least known.
# The noise GP's amplitude has a prior log sigma_g ~ N(0, 0.5^2) so that it cannot collapse to a
# flat noise that the exploration would then trust. The end-of-run picks price the supported
# spread: a risk-seeking pick gains nothing from going where the model extrapolates.
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10, log_sg_prior: [0.0, 0.5]}
  phases:
    - {criterion: random, trials: 20}
    - {criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}
    - {criterion: vrts, trials: 15, kappa_sd: 1.5}
    - {criterion: replicate, trials: 5, kappa_min: -2.0, kappa_max: 2.0}
evaluation: {kappas: [-2.0, 2.0], repeats: 10, spread: supported}
