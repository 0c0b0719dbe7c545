# Every node's parameters, Nav2 layout. The bringup lays the run's own values (world,
# seed, clock, output folder, shared-memory key) over these and writes the result to
# <run folder>/params.yaml. `ros2 param describe <node> <name>` lists each one.
world:
  ros__parameters:
    control_period_s: 0.05        # one lockstep tick: the controller's 20 Hz period
    physics_rate_hz: 240.0
    lockstep_timeout_s: 1.0       # wall s to wait for a tick's answers before going on
    startup_timeout_s: 60.0
    initial_battery_soc: 1.0
    battery_rate_hz: 2.0
    dirt_rate_hz: 10.0

sonar_driver:
  ros__parameters:
    fire_period_s: 0.05           # the chain fires one sonar per 50 ms: each at 6.7 Hz
    noise: true

imu_driver:
  ros__parameters:
    rate_hz: 20.0
    calibration_duration_s: 3.0   # seed: 3 s standstill ...
    calibration_min_samples: 30   # ... and at least 30 samples
    noise: true

wheel_encoder_driver:
  ros__parameters:
    rate_hz: 20.0
    noise: true

cliff_driver:
  ros__parameters:
    rate_hz: 20.0
    noise: true

ukf:
  ros__parameters:
    fast_rate_hz: 20.0            # seed: the fast filter on the IMU ...
    slow_rate_hz: 4.0             # ... and the slow one on the wheels
    wheel_base_m: 0.235
    wheel_radius_m: 0.035
    encoder_counts_per_rev: 20
    accel_noise_std: 0.05         # m/s^2
    gyro_noise_std: 0.01          # rad/s
    process_accel_std: 0.5        # m/s^2
    process_yaw_accel_std: 2.0    # rad/s^2
    process_pose_std: 0.002       # m per fast step
    wheel_speed_noise_std: 0.02   # m/s
    gyro_bias_walk: 0.0005        # rad/s/sqrt(s): the bias state's random walk
    gyro_bias_init_std: 0.005     # rad/s left after the start-up calibration
    gyro_scale_std: 0.02          # prior of the gyro's scale error (fraction)
    wheel_curvature_std: 0.05     # rad/m: prior of the wheels' curvature error
    wheel_slip_per_sqrt_m: 0.005  # rad/sqrt(m): wheel heading error growth per travel
    wheel_turn_slip_per_sqrt_rad: 0.02   # rad/sqrt(rad): ... per turn
    accel_bias_init_std: 0.3      # m/s^2: the accelerometer's forward offset once moving
    accel_bias_walk: 0.1          # m/s^2/sqrt(s): it changes as the body rocks on its casters
    mahalanobis_gate: 0.0         # 0: off

occupancy_grid:
  ros__parameters:
    publish_period_s: 1.0         # wall s between /map and /coverage_map
    save_period_s: 5.0            # wall s between saves to map_path (bringup: <run>/map)
    load_map: ''                  # a map_server YAML to start from
    resume: false                 # start from map_path if saved (bringup: true)
    grid:
      resolution_m: 0.05
      initial_width_m: 8.0        # grows on demand
      initial_height_m: 8.0
      growth_chunk_m: 2.0
      max_extent_m: 200.0
      l_min: -3.5                 # clamps: the map can change its mind
      l_max: 3.5
      prior_prob: 0.5
      occupied_thresh: 0.65
      free_thresh: 0.25
    sonar_model:                  # eqs 3.47-3.51
      fov_rad: 0.5236
      min_range_m: 0.02
      max_range_m: 4.0
      d1_m: 0.04
      d2_m: 0.06
      d3_m: 0.10
      l_occ: 0.85
      l_free: -0.8
      prior_prob: 0.5
      angle_sigma_rad: 0.25
      no_echo_range_m: 1.5        # a missing echo clears this far ...
      no_echo_weight: 0.2         # ... this weakly (a grazing wall returns nothing)
      consensus: true             # false (with shadow_prob 0): the raw eq 3.47 model
      shadow_prob: 0.9            # no free evidence behind cells this sure to be occupied
      shadow_bin_rad: 0.02
    mapper:
      drop_threshold_m: 0.06      # cliff reading beyond this (floor at 0.03) is a drop
      cliff_confirm_readings: 2
      drop_radius_m: 0.05
      brush_width_m: 0.24
      brush_depth_m: 0.04
    mounts:                       # base_link, m and rad (robovac_sim.robot_geometry)
      sonar_left: {x: 0.114907, y: 0.096418, yaw: 0.698132}
      sonar_center: {x: 0.15, y: 0.0, yaw: 0.0}
      sonar_right: {x: 0.114907, y: -0.096418, yaw: -0.698132}
      cliff_left: {x: 0.11, y: 0.1175}
      cliff_right: {x: 0.11, y: -0.1175}

evaluator:
  ros__parameters:
    output_dir: out/run

scripted_driver:
  ros__parameters:
    wait_for_calibration: true
    # A test fixture until the mission exists: a tour of the default room.
    program:
      - "vacuum on"
      - "goto 1.5 2.0"
      - "goto 3.5 1.0"
      - "goto 3.5 3.0"
      - "goto 1.2 3.2"
      - "goto 0.8 2.0"
      - "vacuum off"

bag_recorder:
  ros__parameters:
    topics: []                    # empty: every topic of the graph ...
    exclude: ['^/sim/']           # ... but ground truth, which lives in ground_truth.csv
