# Template for a real rig: copy it and fill in your own plant, drive and encoder.
#   acrobot-hil run --interface socketcan --iface can0 --config configs/rig.yaml
# Commission first with --dry-run (zero torque, live angles) to check the encoder
# signs and zero offsets. SI units; angles in rad unless a field ends in _deg.
plant:                    # the controller's model of your Acrobot
  l_p: 0.75
  l_a: 0.5
  m_p: 7.0
  m_a: 8.0
  g: 9.81

controller:
  kind: lqr               # best robustness score; the largest measured basin is mpc's (docs/findings.md)

limits:
  torque: 150.0           # |tau_a| clamp (N·m): what your drive and gearbox take
  joint_velocity: 15.0    # rad/s
  theta_p_max: 0.8        # rad
  theta_a_max: 2.0        # rad
  com_angle_max: 0.5      # rad

bus:
  interface: socketcan
  channel: can0
  bitrate: 1000000
  cycle_rate: 1000.0      # SYNC rate (Hz); 500 also works
  controller_node_id: 1
  drive_node_id: 2
  encoder_node_id: 3
  heartbeat_producer_ms: 100
  heartbeat_consumer_ms: 300
  rpdo_timeout_cycles: 10
  drive_counts_per_rev: 131072   # 0x6064 counts per joint revolution
  encoder_counts_per_rev: 65536  # 0x6004 counts per revolution
  rated_torque: 100.0            # 0x6076 (N·m): torque is sent in per-mille of it
  drive_eds: null                # path to your drive's EDS; null = the shipped one
  encoder_eds: null

emulator:
  truth_frames: false     # no emulator on a rig bus: nothing may send on 0x7A0..0x7A2 (ground truth)

runtime:
  duration: 30.0
  pacing: wall
  proximal:
    sign: 1
    offset_deg: 0.0       # encoder reading (deg) when the proximal link is upright
  active:
    sign: 1
    offset_deg: 0.0
