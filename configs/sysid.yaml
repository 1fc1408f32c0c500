# The identification experiment (`acrobot-hil sim --config configs/sysid.yaml`, then `acrobot-hil identify`):
# the Acrobot hanging at rest, a seeded multisine on the elbow (controller.kind: sysid), quantised angles.
# The plant section is the starting guess; `identify` writes a copy of its base config with the plant it finds.
# SI units throughout; angles in rad unless a field name ends in _deg.
plant:
  l_p: 0.75
  l_a: 0.5
  m_p: 7.0
  m_a: 8.0
  g: 9.81

controller:
  kind: sysid
  sysid:
    amplitude: 20.0       # N·m peak of the multisine
    f_min: 0.2            # Hz
    f_max: 3.0            # Hz
    n_tones: 12
    envelope_theta_a: 2.0 # rad: the centring spring stiffens beyond this elbow angle
    spring: 5.0           # N·m/rad
    damping: 0.5          # N·m·s/rad
    ramp: 1.0             # s
    seed: 0

limits:
  torque: 500.0

sim:
  duration: 30.0
  step: 0.001
  control_rate: 1000.0
  seed: 0
  encoder_counts_per_rev: 131072
  initial:
    theta_p_deg: 180.0    # hanging
    theta_a_deg: 0.0
