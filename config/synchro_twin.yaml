# Node parameters of synchro_twin (ROS params-file layout). Model parameters come from
# the preset (config/passenger_car.yaml, config/heavy_truck.yaml); any model.<group>.<name>
# key written here overrides the preset, and --ros-args -p NAME:=VALUE overrides both.
synchro_twin:
  ros__parameters:
    preset: passenger_car
    publish_rate_hz: 500.0        # joint_states rate; one fixed step per period [Hz]
    physics:
      max_step_s: 0.002           # longest model step per call [s]
    real_time_factor: 1.0         # 1 = wall clock, 0 = as fast as possible, else >= 0.01
    clock:
      publish: false              # true: publish /clock (the twin is the time source)
    stamp:
      origin: ros_time            # header stamps: ROS time at start + simulated time | zero
    command_timeout_s: 0.5        # a command older than this falls back to zero [s]
    command:
      max_knob_force_n: 1000.0    # larger |shift_force| is rejected [N]; at run time only lowered
      max_sleeve_velocity_m_s: 1.0  # larger |sleeve_velocity| is rejected [m/s]; ditto
      position_gain_1_s: 40.0     # joint_commands position targets: velocity per metre of error
    actuation:
      mode: force                 # force | velocity
    mesh_angle_rad: .nan          # NaN = drawn from the seeded generator
    seed: 0
    recording:
      enabled: false
      directory: .                # at run time only under root
      root: ''                    # read-only; empty = directory at start
      topics: [joint_states, phase, shift_report, shift_force, sleeve_velocity, /diagnostics]
      compression: zstd
      max_loss_s: 1.0             # a crash loses at most this much of the session [s]
      bag_folder: false           # true: a rosbag2 bag folder (NAME/NAME_0.mcap, metadata.yaml)
    foxglove:
      enabled: false              # true: live view for Foxglove (needs foxglove-sdk)
      host: 127.0.0.1             # bind address; 0.0.0.0 serves other machines too
      port: 8765                  # 0 = any free port (logged)
      max_rate_hz: 0.0            # per channel; 0 = every message
