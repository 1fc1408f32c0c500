# configs/evidence-150.yaml with `adaptive-lqr` as the law and a 20 ms learning phase
# (controller.adaptive.learn_time: 0.02; the default is 0.05 s). On this set-up (the perfect twin, the law on the
# exact state, 150 N·m) it keeps every fine model level of the robust study, ±1-5 % in each of m_p, m_a, l_p,
# l_a, from the starts of seeds 0 and 1 (docs/adaptive.md, "With controller.adaptive.learn_time: 0.02").
# The rest of this file is evidence-150.yaml unchanged.
plant:
  l_p: 0.75
  l_a: 0.5
  m_p: 7.0
  m_a: 8.0
  g: 9.81

controller:
  kind: adaptive-lqr
  adaptive:
    learn_time: 0.02   # s of probe alone before the feedback starts
  kapitza:
    k_p_theta: 900.0
    k_d_theta: 900.0
    k_p_r: 350.0
    k_d_r: -900.0   # printed negative in section IV; kept literal
    theta_des: 0.0
    r_des: null     # null = fully extended CoM radius (paper-notes)

# The sweeps (roa, robust) hand the exact state to the law, as every published table did: no estimator.
# configs/paper.yaml runs the laws behind its Kalman stage, about three times the cost per batch step;
# configs/evidence-150-kalman.yaml is this file with it (docs/findings.md, "How the evidence was measured").
estimator:
  kind: none

limits:
  torque: 150.0     # N·m

sim:
  duration: 10.0
  step: 0.0001
  control_rate: 1000.0
  seed: 0
  initial:
    theta_p_deg: 10.0   # Fig. 3
    theta_a_deg: -35.0

emulator:
  twin:
    kind: perfect   # the plant the published evidence was measured on (docs/twin.md)
