# configs/learned.yaml with the paper's network (the dilated FCN LeNet, 8 rotated passes) instead
# of the bundled single-pass student distilled from it: 13x slower to segment, 0.9 points more
# layer AP on the test split (experiments/results/distill.md; the networks' MODEL_CARD.md).
# Everything else as in configs/learned.yaml.
#
# navstack stack config with the learned-collision layer (the paper's method as a plugin).
#
# The learned layer segments the static map with the collision network at 8 orientations:
# table tops, chair seats, overhangs and glass the laser never saw. A prediction is not a wall:
# only cells above `threshold` are LETHAL; below it, a graded cost steers the planner around
# likely collisions, and what the robot finds on its way proves cells free (swept) or confirms
# a prediction (a bump). The bumper layer still records every
# bump, and inflation (always last) spreads cost around both. Bumper marks and a fine-tuned
# network are the robot's memory: a scenario carries them from run to run unless its
# `memory: {across_runs: false}` (or `layers: [...]`) says otherwise.
# Layout and keys as in configs/baseline.yaml.

costmap:
  robot_radius: 0.275
  update_frequency: 5.0
  plugins:
    - name: static_layer
      type: static
      track_unknown_space: true
    - name: learned_layer
      type: learned
      model: ../navstack/data/models/dilated_fcn_lenet_60   # the paper's network (MODEL_CARD.md)
      orientations: 8
      # The score is a calibrated collision probability (navstack evaluate: ECE ~2%; the
      # paper network's never exceeds 0.53); cells the map shows occupied score above every
      # prediction. Settings chosen on the validation split's benchmark pairs.
      threshold: 0.5             # LETHAL only where a collision is more likely than not
      graded: true               # below it, a cost in the robot's C-space the planner avoids
      graded_min: 0.3            #   when it can and crosses when it must
      graded_cost: 150
      clear_swept: true          # cells the body swept without a bump are free from then on
      confirm_radius: 1.0        # a bump confirms the prediction it met (glass, a table top)
      confirm_min: 0.3
      confirm_lethal: true
      # speed_limit: 0.3         # optional: slow down near unproven predictions (m/s)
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
