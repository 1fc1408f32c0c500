# configs/evidence-150-kalman.yaml with the elbow dither and the stuck-base hold on (controller.dither; docs/controllers.md,
# "Coulomb friction at the base"): what `python -m acrobot_hil.control.coulomb --config` measures the dither with.
# Everything else is evidence-150-kalman.yaml's.
# configs/evidence-150.yaml with configs/paper.yaml's estimator: the laws behind the Kalman stage, as `run`
# and `sim` run them (the sweeps still run the perfect twin, exact sensing except where a level asks
# otherwise). docs/findings.md, "Robustness behind the Kalman stage".
# SI units throughout; angles in rad unless a field name ends in _deg.
plant:
  l_p: 0.75
  l_a: 0.5
  m_p: 7.0
  m_a: 8.0
  g: 9.81

controller:
  kind: kapitza
  kapitza:
    k_p_theta: 900.0
    k_d_theta: 900.0
    k_p_r: 350.0
    k_d_r: -900.0   # printed negative in section IV; kept literal
    theta_des: 0.0
    r_des: null     # null = fully extended CoM radius (paper-notes)
  dither:
    amplitude: 100.0    # N·m square wave at the elbow, 50 Hz, faded out from 0.3° to 0.05° of state envelope
    frequency: 50.0     # Hz
    hold: true          # elbow hold once the base has stopped within 0.45° of upright

estimator:
  kind: kalman      # as configs/paper.yaml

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
    kind: perfect
