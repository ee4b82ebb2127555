# navstack stack config with the learned-collision layer (the paper's method as a plugin).
#
# The learned layer segments the static map with the collision network (the bundled single-pass
# student of the paper's network; configs/learned_paper_network.yaml runs the paper's own):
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
      # the student fine-tuned on the simulator's ground truth (its MODEL_CARD.md); null = the
      # bundled student it started from (navstack/data/models/student_96)
      model: ../navstack/data/models/student_truth
      orientations: 8
      # The score is a calibrated collision probability (navstack evaluate: ECE ~2%); cells
      # the map shows occupied score above every prediction. Threshold, doubt_max and
      # relax_levels chosen for this model on 25 validation worlds (375 pairs; 0.45, 0.55 and
      # 0.75 lost goals or added bumps), then checked on 48 more (720 pairs): README,
      # "Navigation benchmark".
      threshold: 0.65            # LETHAL where a collision is more likely than not
      graded: true               # below it, a cost in the robot's C-space the planner avoids
      graded_min: 0.3            #   when it can and crosses when it must
      graded_cost: 150
      clear_swept: true          # cells the body swept without a bump are free from then on
      confirm_radius: 1.0        # a bump confirms the prediction it met (glass, a table top)
      confirm_min: 0.3
      confirm_lethal: true
      # A weak prediction that makes the first plan to a goal over 2 x + 1 m longer than the
      # way through it (a doorway it closes) is tried: the robot drives through slowly, and
      # passing clears it, a bump confirms it (it ends a detour along unseen glass in a
      # doorway the model took for a door).
      doubt_max: 0.75
      doubt_speed: 0.3
      # No way to the goal: soften the predictions scoring at most 0.75 first, then 0.9, then
      # all, planning between the steps (a weak false wall opens before a confident table top).
      relax_levels: [0.75, 0.9]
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
