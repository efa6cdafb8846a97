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
algorithm:
  name: vbo
  model: {kind: vhgp, restarts: 10}
  phases:
    - {criterion: random, trials: 20}
    - {criterion: ei, trials: 15, xi: 1.0, epsilon: 0.2}
    - {criterion: rcb, trials: 15, kappa_sd: 1.0}
evaluation: {kappas: [-2.0, 2.0], repeats: 10}
