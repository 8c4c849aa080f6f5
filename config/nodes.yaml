# Parameters of the ROS 2 nodes (ros__parameters layout), the ones a crane computer tunes.
# ./crane run passes this file first and then its own per-run file (config file, scenario,
# mode, controller). The crane, task and sensors themselves come from config/crane.yaml.
# /**/NAME matches the node NAME in any namespace (./crane run --namespace /crane1).
/**/crane_plant:
  ros__parameters:
    command_timeout: 0.5      # realtime: no command for this long and the drive brakes to rest [s]
    lockstep_command_timeout: 5.0  # lockstep: the same, in wall time at a command instant [s]
    ground_truth_period: 0.0  # state topic period [s]; 0: sensing.period (200 Hz)
/**/crane_controller:
  ros__parameters:
    estimate_timeout: 0.3     # realtime: no estimate for this long triggers a safe stop [s]
    # The tunables named as config/crane.yaml keys (limits.a_max, baselines.e2_kp, mpc.solver,
    # ...; README, Tuning a running crane) default to the loaded configuration's values;
    # set here, they change this node's only (a run's --set changes every node's).
/**/crane_recorder:
  ros__parameters:
    compression: zstd         # MCAP chunk compression: zstd, lz4 or none
    flush_period: 0.5         # what was received reaches the file this often [s]
    max_bag_size: 0           # split to NAME_1.mcap, ... at this size [bytes]; 0: never
    max_bag_duration: 0.0     # ... or after this long [s]; 0: never
    niceness: 5               # of the writing thread only: the control loop comes first
