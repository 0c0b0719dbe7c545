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
    gyro_scale_std: 0.01          # prior of the gyro's scale error (fraction, ~1 %)
    wheel_curvature_std: 0.03     # rad/m: prior of the wheels' curvature error
    wheel_turn_scale_std: 0.005   # prior of the wheels' turn-scale error (fraction)
    wheel_slip_per_sqrt_m: 0.005  # rad/sqrt(m): wheel heading error growth per travel
    wheel_turn_slip_per_sqrt_rad: 0.005  # rad/sqrt(rad): ... per turn
    accel_bias_init_std: 0.3      # m/s^2: the accelerometer's forward offset once moving
    accel_bias_walk: 0.1          # m/s^2/sqrt(s): it changes as the body rocks on its casters
    standstill_s: 0.25            # s without an encoder tick: standing still ...
    standstill_gyro_gate: 0.008   # rad/s: ... if the gyro's mean over those 0.25 s reads its
                                  # bias to this (0: off)
    standstill_yaw_rate_std: 0.001   # rad/s: the zero angular-rate update's noise
    heading_repeat_band: 2.0      # no tick since the last slow step: the wheels' heading (the
                                  # same reading again) fused only beyond this many sigmas of
                                  # its quantization from the estimate (0: fused as new)
    mahalanobis_gate: 0.0         # 0: off
    heading_slip_gate: 4.0        # wheel heading innovation beyond this many sigma: the
                                  # wheels slipped, re-anchor their heading (0: off)
    use_magnetometer: true        # fuse /imu/mag turning on the spot (models.py: F, h)
    mag_noise_std_ut: 1.0         # uT per axis per sample
    mag_field_init_std_ut: 15.0   # uT: the local field, unknown at the start
    mag_hard_iron_init_std_ut: 10.0  # uT: the hard-iron offset, unknown at the start
    mag_field_walk_ut: 6.0        # uT/sqrt(m): how fast the indoor field changes as it drives
    mag_field_correlation_m: 1.5  # m: the field's ties to the other states fade over this
                                  # distance driven (0: never, a plain random walk)
    mag_max_speed_m_s: 0.05       # fused only this slow (on the spot) (0: always)
    mag_gate: 5.0                 # mag innovations beyond this many sigma are skipped (0: off)

occupancy_grid:
  ros__parameters:
    publish_period_s: 1.0         # s of sim time (ROS time) between /map and /coverage_map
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
      confirm_range_m: 0.8        # occupied only once an echo from nearer confirmed it: the
                                  # arc (z * fov) is then narrower than a 0.43 m passage (0: off)
      unconfirmed_prob: 0.6       # until then exported at most this (uncertain: costed unknown)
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
      grazing_angle_rad: 1.05     # a wall met beyond 60 deg of its normal echoes rarely:
      grazing_free_weight: 0.1    # ... free evidence on a believed wall scaled so (1: off)
      mirror_angle_rad: 1.30      # ... and none beyond 74.5 deg (a mirror)
      grazing_window_m: 0.15      # neighbourhood a wall's line is read from
      grazing_min_mass: 0.5       # ... holding at least this sum of p - 0.5 (no stray pair)
    mapper:
      drop_threshold_m: 0.06      # cliff reading beyond this (floor at 0.03) is a drop
      cliff_confirm_readings: 2
      drop_radius_m: 0.05
      brush_width_m: 0.24
      brush_depth_m: 0.04
      repeat_distance_m: 0.01     # a sonar this close to where it was, turned less than
      repeat_angle_rad: 0.02      # this, reading a range within repeat_range_m of its
      repeat_range_m: 0.08        # first: the k-th such reading weighs 1/k (0: off)
    pose_sync:                    # pose_sync.PoseSyncConfig: each reading at its stamp's pose
      history_s: 2.0              # UKF poses kept (stamp span) for readings to look up
      max_wait_s: 1.0             # a reading waits at most this for the pose of its stamp
    mounts:                       # base_link, m and rad (robovac_sim.robot_geometry)
      sonar_left: {x: 0.114907, y: 0.096418, yaw: 0.698132}
      sonar_center: {x: 0.15, y: 0.0, yaw: 0.0}
      sonar_right: {x: 0.114907, y: -0.096418, yaw: -0.698132}
      cliff_left: {x: 0.11, y: 0.1175}
      cliff_right: {x: 0.11, y: -0.1175}

astar_planner:
  ros__parameters:
    search_factor: 3              # astar.plan's coarse blocks: 3 x 5 cm = 15 cm (1..4)
    waypoint_spacing_m: 0.25      # /plan waypoints at most this far apart
    start_snap_m: 0.5             # start in the inflated zone: nearest passable cell this near
    goal_snap_m: 0.2              # impassable goal moves this far at most, else goal_blocked
    pad_margin_m: 1.0             # unknown cells round start and goal beyond the map
    max_grid_m: 40.0              # planning grid side limit (cropped round start and goal)
    mark_radius_m: 0.08           # collision mark: occupied disc before inflation
    mark_lifetime_s: 300.0        # sim s a mark outlives its goal (0: its goal only)
    max_marks: 200                # oldest dropped first
    deviation_m: 0.35             # pose farther than this from the path: replan
    path_hysteresis_m: 0.02       # blocked where clearance < radius + margin - this
    min_replan_period_s: 1.0      # sim s between replans at least
    max_replans: 20               # per goal, then UNREACHABLE reason=retries
    max_collisions: 5             # per goal, then UNREACHABLE reason=collisions
    max_goal_time_s: 140.0        # sim s per goal at most, then UNREACHABLE reason=timeout
                                  # (0: no limit) ...
    goal_time_base_s: 30.0        # ... and at most this plus ...
    goal_time_per_m_s: 30.0       # ... this per metre from the robot when the goal was set
    max_probes: 6                 # probe plans per goal after a strict no_path (0: off)
    probe_cost: 40.0              # per cell length of believed-occupied cells in a probe plan
    probe_depth_power: 2.0        # ... and probe_cost * depth^2 in their inflation
    probe_detour_factor: 1.3      # probe, too, where the strict plan costs 1.3x the probe plan
    goal_confirm_m: 1.0           # a blocked goal farther than this is probed, not given up
    probe_mark_radius_m: 0.15     # occupied cells this near a probe mark: confirmed, not probed again
    probe_mark_reach_m: 0.5       # a probe mark only on cells this near the robot when it stopped
    probe_commit_m: 0.6           # this near a probe crossing, or a strict path's newly closed
                                  # cells: look there before a strict detour
    check_period_s: 0.1           # wall s between checks for a replan the rate limit deferred
    diagnostics_period_s: 1.0     # wall s between /diagnostics
    cspace:                       # config_space.CSpaceConfig
      robot_radius_m: 0.165
      margin_m: 0.02              # inflation radius = robot_radius_m + margin_m
      occupied_threshold: 65      # map value >= this: obstacle
      free_threshold: 25          # <= this: known free floor; between, and -1: unknown
      free_cost: 1.0              # per cell length on free floor
      unknown_cost: 3.0           # per cell length on unknown cells (.inf: impassable)
      soft_cost: 2.0              # extra cost at the inflation boundary ...
      soft_range_m: 0.15          # ... falling to 0 over this distance

pid_controller:
  ros__parameters:
    wheel_radius_m: 0.035         # rim speed = /joint_states velocity * this
    left_joint: left_wheel_joint
    right_joint: right_wheel_joint
    frame_id: odom                # of /plan, /map and /controller/collision
    own_command_memory: 10        # own /cmd_vel (v, omega) pairs recognised on return
    diagnostics_period_s: 1.0     # wall s
    motion:                       # controller.MotionConfig: the state machine
      cmd_vel_timeout_s: 0.5      # an external /cmd_vel overrides the PID this long
      pose_timeout_s: 0.5         # an older /odometry/filtered stops the robot
      blocked_timeout_s: 3.0      # held at ~zero this long while following: BLOCKED
      blocked_speed_m_s: 0.01     # "~zero": |v| + |omega| l / 2 below this
      backoff_speed_m_s: 0.08     # after a collision: reverse at this speed ...
      backoff_distance_m: 0.1     # ... this far ...
      backoff_timeout_s: 3.0      # ... or this long, then wait for a new /plan
      max_collisions: 3           # collisions on the way to one goal: FAILED
      replan_timeout_s: 5.0       # no new /plan this long after backing off: FAILED
      nominal_period_s: 0.05      # dt of a cycle whose stamp is not newer than the last
      max_dt_s: 0.25              # longer gaps are clamped
      standstill_every_s: 5.0     # moving this long without standing still: pause, so
                                  # the UKF's zero-rate update pins the gyro bias (0: off)
      standstill_pause_s: 1.5     # ... this long with both wheels stopped
      standstill_speed_m_s: 0.005 # a wheel slower than this is stopped
      look_after_s: 1.0           # forward motion held this long: look both ways (0: off)
      look_angle_rad: 0.45        # ... turning this far each way on the spot
      look_rate_rad_s: 0.8
      look_dwell_s: 0.5           # ... standing this long at each side
      look_again_m: 0.1           # once per place (and goal)
      look_clearance_m: 0.04      # an echo this near the rim when a look begins: back off first
      look_backoff_m: 0.05        # ... at most this far (0: off)
      drop_retreat_m: 0.10        # held by a drop ahead: reverse this far, once per plan (0: off)
      drop_retreat_after_s: 0.5   # ... after being held this long
    position:                     # pid.PositionControlConfig, eqs 3.64-3.69
      distance: {kp: 3.0, ki: 0.1, kd: 0.0, integral_window_s: 1.0}
      heading: {kp: 2.5, ki: 0.5, kd: 0.1, integral_window_s: 1.0}
      speed_limit_m_s: 0.3        # K_c: 0.35 m/s at full duty less 15% headroom
      taper_m_s: 0.2              # K_a
      max_turn_rate_rad_s: 2.0
      wheel_base_m: 0.235         # = motor.wheel_base_m
      goal_tolerance_m: 0.03
      waypoint_tolerance_m: 0.1
      rotate_in_place_rad: 0.785  # heading error beyond this: turn on the spot (1.5708: cos rule)
      line_up_rad: 0.05           # past a precise waypoint (a throat's approach): turn on
                                  # the spot until facing the next this closely
    predict:                      # safety.predict_footprint_collision on the /map
      enabled: true
      horizon_s: 1.0              # the seed: 1 s ahead at 20 Hz
      rate_hz: 20.0
      margin_m: 0.02              # the least margin: in a passage the plan threads
      min_time_s: 0.25            # contact sooner than this: stop
      comfort_margin_m: 0.05      # the margin wherever the plan leaves room for it
      passage_margin_m: 0.005     # the least margin in a passage the plan threads
      narrow_lookahead_m: 0.6     # plan points this near say if the robot is in a passage
      crossing_comfort_m: 0.2     # ... but a crossing of the map's obstacles only this near
      steer_max_rad: 0.5          # held within comfort_margin_m of the map: a clear heading
      steer_step_rad: 0.05        #   this near (0: off), searched in these steps,
      steer_speed_m_s: 0.08       #   crept along at this speed
      steer_turn_rate_rad_s: 0.6  #   after turning to it at this rate
      caution_speed_m_s: 0.12     # at most this fast where the rim would come within
      caution_margin_m: 0.08      #   this of a cell mapped above free (0: off)
    safety:                       # safety.SafetyConfig: sonar, cliff, silence
      robot_radius_m: 0.165
      stop_distance_m: 0.02       # seed: >= 1 cm before an object
      control_period_s: 0.05
      approach_time_s: 0.4
      cone_samples: 7
      drop_threshold_m: 0.06      # cliff reading beyond this (floor at 0.03): a drop
      sensor_timeout_s: 0.5       # a sonar or cliff stream silent this long: stop
      max_reverse_m_s: 0.1        # backing is blind
      echo_memory_s: 2.0          # near echoes limit the speed this long after (0: off):
      echo_memory_range_m: 0.5    #   those nearer than this, as points in odom across
      echo_memory_cone_fraction: 0.5  # the central half of the cone, dropped when a
      echo_memory_carve_m: 0.03   #   later echo comes from this far beyond them;
      echo_memory_confirm_m: 0.05 #   counted once a later echo lands this near
      echo_memory_confirm_s: 0.5  #   within this time (a lone outlier never is)
      echo_memory_max_points: 600
    motor:                        # motor_control.MotorControlConfig, eqs 3.59-3.62
      wheel_base_m: 0.235
      speed_per_duty_m_s: 0.35
      deadband_duty: 0.05
      kp: 0.4
      k_omega: 0.1175             # l / 2
      ki: 6.0
      integral_limit_duty: 0.3
      speed_filter_s: 0.1
      motor_time_constant_s: 0.1
      max_duty: 1.0
      stop_speed_m_s: 0.001
      brake: true                 # a stop reverses a turning wheel's momentum out (false: coast)
    collision:                    # collision_detector.CollisionDetectorConfig (seed)
      speed_threshold_m_s: 0.05   # R_v
      turn_threshold_rad_s: 0.4   # R_omega
      stall_speed_m_s: 0.025
      consecutive_cycles: 10      # K_cc
    impact:                       # controller.ImpactConfig: a stall with slipping wheels
      enabled: true
      threshold_m_s2: 0.5         # forward accel this far below its running level
      steady_accel_m_s2: 0.25     # judged only while the command is steady
      min_speed_m_s: 0.05
      baseline_samples: 4
      confirm_samples: 6          # no rebound (a bump) in this many samples after ...
      lost_speed_fraction: 0.5    # ... and this much of the commanded speed lost by then
      motor_time_constant_s: 0.1
      pitch_time_constant_s: 2.0  # a tilt (sill, rug edge) is no deceleration: g sin of
                                  # the pitch change (gyro y, forgotten this fast) is removed
      rocking_rate_rad_s: 0.2     # samples pitching faster stay out of the running level
    crossing:                     # crossing.CrossingConfig: a passage not much wider
      enabled: true               # than the robot: line up on its axis, then take the
                                  # estimate's drift against the jambs out (the side sonars)
      approach_min_m: 0.15        # the line-up point: a path vertex on the axis this far ...
      approach_max_m: 0.45        # ... to this far before the middle
      axis_tolerance_m: 0.02
      approach_speed_m_s: 0.12    # from there into the throat at most this fast
      max_heading_rad: 0.25       # ranges taken only facing along the axis this closely ...
      min_depth_m: 0.12           # ... and at least this far before the middle
      window_readings: 24         # the corners are fitted to the last this many ranges ...
      min_readings: 5             # ... of which this many must be the corners' ...
      max_rms_m: 0.01             # ... fitting them this well (the HC-SR04: ~3 mm) ...
      max_shift_std_m: 0.01       # ... with the sideways shift this well determined
      max_fix_m: 0.08             # larger: no drift, ignored
      before_m: 0.6               # applied from this far before the middle ...
      after_m: 0.35               # ... to this far beyond it
      max_lateral_m: 0.15         # ... within this of the axis
    map:                          # /map -> configuration space for the predictive check
      occupied_threshold: 65
      free_threshold: 25
    mounts:                       # base_link, m and rad (robovac_sim.robot_geometry)
      sonar_left: {x: 0.114907, y: 0.096418, yaw: 0.698132, field_of_view: 0.5236, min_range: 0.02, max_range: 4.0}
      sonar_center: {x: 0.15, y: 0.0, yaw: 0.0, field_of_view: 0.5236, min_range: 0.02, max_range: 4.0}
      sonar_right: {x: 0.114907, y: -0.096418, yaw: -0.698132, field_of_view: 0.5236, min_range: 0.02, max_range: 4.0}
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

goal_sequencer:
  ros__parameters:
    # A test fixture until the mission exists: `robovac-bringup --goals` sets the goals.
    goals: ['']
    goal_timeout_s: 180.0         # sim s per goal before it counts as a timeout
    settle_s: 1.0                 # sim s standing after calibration and between goals
    resend_s: 1.0                 # sim s without a planner status naming the goal: send again

bag_recorder:
  ros__parameters:
    topics: []                    # empty: every topic of the graph ...
    exclude: ['^/sim/']           # ... but ground truth, which lives in ground_truth.csv
