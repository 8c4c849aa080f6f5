# Hardware mode (./crane up --hardware, the hardware graph tests): laid over config/crane.yaml
# as a scenario file is. The estimator and the controller run on the host clock against a
# drive's topics (a real crane's, or crane_drive, the emulator of config/drive_emulator.yaml),
# no plant and no sensor node. What differs from the simulated crane is what the drive's
# sensors are:
sensing:
  ideal: false               # a drive publishes positions; the estimator makes the state
  period: 0.01               # the drive's measurements come at 100 Hz [s]
  delay: 0.0                 # stamped at acquisition: the estimator predicts to the stamp
  encoder_resolution: 1.0e-4 # the drive's encoder step [m] (the emulator's)
  swing_noise: 2.0e-4        # the drive's swing sensor's standard deviation [rad]
  dropout: 0.0               # the simulated sensors' only: a drive's losses are its own
estimator:
  # the trolley follows the commanded acceleration through the drive's speed loop (its lag
  # tau), which the filter's model (9) does not know: a larger unmodelled acceleration
  accel_noise: 0.05
