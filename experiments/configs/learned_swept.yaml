# Ablation: what the robot has proved alone (issue 9, item 3): the paper's layer plus cells
# the body swept becoming free. Used by experiments/nav_benchmark.py.

costmap:
  robot_radius: 0.275
  update_frequency: 5.0
  plugins:
    - name: static_layer
      type: static
      track_unknown_space: true
    - name: learned_layer
      type: learned
      model: null
      orientations: 8
      threshold: 0.5
      clear_swept: true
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
