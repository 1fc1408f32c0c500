# configs/evidence-150.yaml with controller.kind lqr and the factors of `python -m acrobot_hil.control.scenario_gain`
# (docs/controllers.md, "Fixed gains against the fine levels"): factors 1.12281, 1.11667, 0.98540, 0.96214; stage 2 (with the box corners): 492 training cases, lost 44 → 60, cost 24.397 → 23.906
plant:
  l_p: 0.75
  l_a: 0.5
  m_p: 7.0
  m_a: 8.0
  g: 9.81
controller:
  kind: lqr
  kapitza:
    k_p_theta: 900.0
    k_d_theta: 900.0
    k_p_r: 350.0
    k_d_r: -900.0
    theta_des: 0.0
    r_des: null
  lqr:
    gain_factors:
    - 1.12281
    - 1.11667
    - 0.9854
    - 0.96214
estimator:
  kind: none
limits:
  torque: 150.0
sim:
  duration: 10.0
  step: 0.0001
  control_rate: 1000.0
  seed: 0
  initial:
    theta_p_deg: 10.0
    theta_a_deg: -35.0
emulator:
  twin:
    kind: perfect
