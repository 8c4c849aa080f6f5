# The drive emulator (crane_core/drive_emulator.py, node crane_drive): a velocity-mode crane
# drive with its sensors, the reference implementation of the driver contract (README,
# "Connecting a real crane") and the other end of hardware mode's tests. SI units (REP 103).
# Every key is required. The crane is the one of config/crane.yaml.

plant:
  M: 7.0          # trolley mass [kg]
  m: 1.025        # payload mass [kg]
  l: 0.75         # rope length [m]
  g: 9.8          # [m/s^2]

friction:         # eq. (4): only in the reported force; the speed loop overcomes it
  f_r0: 4.4
  k_p: 0.05
  k_r: 0.45
  xi: 0.01

drive:
  command_input: velocity   # velocity (cmd/velocity) or acceleration (cmd/accel)
  command_period: 0.1       # a cmd/velocity ramp lasts this: the controller's period [s]
  tau: 0.02                 # speed loop, dv/dt = (v_ref - v) / tau [s] (README: 0.05 s)
  step: 0.001               # RK4 step [s]
  v_max: 0.4                # [m/s]; a command beyond it is dropped, the reference kept within
  a_max: 0.2                # [m/s^2]; the reference ramps no faster, the timeout's stop too
  command_timeout: 0.5      # no command received for this long: ramp to rest at a_max [s]
  command_window: 1.0       # a command stamped further from the host clock is dropped [s]
                            # (one that came more than command_timeout late is stale, too)
  tick: 0.002               # the node integrates and sends this often (steady clock) [s]

sensors:
  period: 0.01              # 100 Hz on the host clock's grid [s]
  stamp_jitter: 0.001       # each acquisition up to this before or after its slot [s]
  send_delay: 0.003         # sent up to this after acquisition [s]
  dropout: 0.02             # probability that a measurement is not sent
  encoder_resolution: 1.0e-4  # trolley encoder step [m]
  swing_noise: 2.0e-4       # standard deviation of the swing sensor [rad]
  state_period: 0.02        # the true state on `state`, for tests and bags (50 Hz) [s]
  seed: 11
