# configs/evidence-150.yaml with the elbow dither and the stuck-base hold on (controller.dither; docs/controllers.md,
# "Coulomb friction at the base"): what `python -m acrobot_hil.control.coulomb --config` measures the dither with.
# Everything else is evidence-150.yaml's.
# configs/paper.yaml under a 150 N·m torque bound: the set-up of the published evidence
# (docs/findings.md: region of attraction, robustness, the Fig. 4 push; bench/evidence/rerun.sh reruns them).
# The MPC plans, and LQR-I stops integrating, at limits.torque (their torque_limit defaults to
# it), so this one number bounds the plant's torque and both controllers' designs.
# Those runs were made on the perfect twin (true plant = this model, exact velocities, ideal motor),
# so this config keeps it; configs/paper.yaml runs on the realistic twin (docs/twin.md).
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
