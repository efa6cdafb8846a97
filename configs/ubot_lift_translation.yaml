# Thesis 5.3.2, translation-averse context: Q_tr = diag(0.002, 0.001, 0.5, 0.5, 0.05), c_tr = 0.001 (eq. 5.17): 5 episodes of risk-averse (κ = 2)
# RSSGD under the transformed cost, starting from the offline risk-averse selection of a ubot_lift run
# (`varisk reselect RUN --local --center final ... --kappa 0,2 --weight ...`, row 1 = κ = 2):
#   varisk run configs/ubot_lift_translation.yaml --from results/ubot-lift:SELECTION:1
# Without --from (or algorithm.start) it starts from the initial lifting policy of configs/ubot_lift.yaml.
name: ubot-lift-translation
seed: 0
task: {name: ubot_lift, params: {horizon: 6.0, record_hz: 100.0, goal_speed: 0.05}}
policy: {kind: lift_spline}
cost:
  weights: {wheel_x: 0.002, wheel_v: 0.001, pitch: 0.5, pitch_rate: 0.5, height_error: 0.05, power: 0.001}
algorithm:
  name: rssgd
  model: {kind: vhgp, restarts: 10, optimizer: slsqp}
  eta: 0.5
  sigma: 0.075
  epsilon_factor: 3.5
  step_range: [0.01, 0.5]
  kappa: 2.0
  theta0: [0.8567, 1.3033, 1.9033, 0.8267, 0.3, 0.3, 0.3]
  phases:
    - {criterion: rssgd, trials: 5}
evaluation: {kappas: [], repeats: 0}
