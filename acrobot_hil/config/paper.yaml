# Section IV of Chen et al., "Analytical Solution to Global Dynamic Balance
# Control of the Acrobot": point masses at the link tips, section IV gains.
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
    # Posture loop (our modification, docs/controllers.md): gains derived from the model at start-up
    # (null = the law linearised at the upright equals the LQR with posture.q/r); clamp 0.1 rad.

# The controller runs on a Kalman estimate from the quantised angles, not on the drive's differenced
# velocity (one count at 1 kHz is 0.048 rad/s): docs/controllers.md.
estimator:
  kind: kalman

limits:
  torque: 500.0

sim:
  duration: 10.0
  step: 0.0001
  control_rate: 1000.0
  seed: 0
  initial:
    theta_p_deg: 10.0   # Fig. 3
    theta_a_deg: -35.0
