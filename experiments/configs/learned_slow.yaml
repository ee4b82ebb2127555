# configs/learned.yaml with the speed limit of active confirmation on: what slowing down near
# unproven predictions costs in time and gains. Used by experiments/nav_benchmark.py.

costmap:
  robot_radius: 0.275
  update_frequency: 5.0
  plugins:
    - name: static_layer
      type: static
      track_unknown_space: true
    - name: learned_layer
      type: learned
      model: null                # null = the bundled model (navstack/data/models/)
      orientations: 8
      # The score is a calibrated collision probability (navstack evaluate: ECE ~2%; the
      # bundled model's never exceeds 0.53); cells the map shows occupied score above every
      # prediction. Settings chosen on the validation split's benchmark pairs.
      threshold: 0.45            # LETHAL where a collision is about as likely as not
      graded: true               # below it, a cost in the robot's C-space the planner avoids
      graded_min: 0.3            #   when it can and crosses when it must
      graded_cost: 150
      clear_swept: true          # cells the body swept without a bump are free from then on
      confirm_radius: 1.0        # a bump confirms the prediction it met (glass, a table top)
      confirm_min: 0.3
      confirm_lethal: true
      doubt_max: 0.55            # as configs/learned.yaml
      doubt_speed: 0.3
      speed_limit: 0.3           # slow down near unproven predictions (m/s)
      speed_limit_score: 0.3
    - name: bumper_layer
      type: bumper
      radius: 0.05
      face: 0.2                  # the face met, 0.2 m either side (softened when no path)
    - name: inflation_layer
      type: inflation
      inflation_radius: 0.55
      cost_scaling_factor: 10.0

planner:
  tolerance: 0.25
  allow_unknown: true

controller:
  sim_time: 1.7
  max_vel_x: 0.5
  max_vel_theta: 1.5
  xy_goal_tolerance: 0.2

smoother:
  max_velocity: [0.5, 1.5]
  max_accel: [1.0, 3.0]
  max_jerk: [5.0, 15.0]

behavior:
  backup_distance: 0.3
  max_recoveries: 6
