# The Fig. 4 push over the bus (built-in lockstep emulator, realistic twin), the MPC with the rig settings.
plant: {l_p: 0.75, l_a: 0.5, m_p: 7.0, m_a: 8.0, g: 9.81}
controller:
  kind: mpc
  mpc: {solve: inline, tracking: true, disturbance: active}   # offset-free on d̂_a only (docs/mpc.md)
# A quiet acceleration model: the rates the MPC sees from the quantised angles hunt less (docs/mpc.md).
estimator: {kind: kalman, disturbance_walk: 1.0, accel_noise: 0.01}
limits: {torque: 150.0}
# The drive's heartbeat watchdog is wall-clock; inline MPC solves on a loaded 2-core host stall the host for
# up to ~0.2 s in lockstep (the plant waits, the watchdog does not): a longer timeout for this measurement only.
bus: {heartbeat_consumer_ms: 3000}
# Likewise the drive's wall-clock SYNC-loss watchdog (EMCY 0x8700): at load 14 it stopped a first run at cycle 4345.
emulator: {lockstep_sync_timeout_s: 3.0}
sim:
  duration: 10.0
  initial: {theta_p: 0.0, theta_a: 0.0}
  disturbances: [{t_start: 0.0, t_end: 3.0, fx: 5.0}]
