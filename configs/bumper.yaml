# navstack stack config: the baseline plus a bumper layer that remembers every collision.
#
# Each bump marks its impact point LETHAL (a disc of `radius`) in the bumper layer. The marks
# survive recovery clearing, and they are the robot's memory: a scenario carries them to the
# next run (its `memory: {across_runs: true}`, the default) and writes them to OUT/memory.npz,
# so the robot avoids what it hit before, also after a restart (`navstack run --memory`).
# Layout and keys as in configs/baseline.yaml.

costmap:
  robot_radius: 0.275
  update_frequency: 5.0
  plugins:
    - name: static_layer
      type: static
      track_unknown_space: true
    - name: bumper_layer
      type: bumper
      radius: 0.05               # metres around each impact point
      # An edge met at one point goes on (a table top, a glass wall): also mark 0.2 m of the
      # face either side, square to the bump's direction. That part is belief: when the
      # planner finds no way it is softened for the rest of the run, the point stays LETHAL.
      # Chosen on validation pairs: 0.27 -> 0.22 collisions per run on the val split (100 %
      # success both), 0.29 -> 0.25 on 25 validation worlds (94.1 -> 94.7 %); 0.1 and 0.3
      # gained less. Without the softening, 0.2 cost 8.9 points of success.
      face: 0.2
      combination: max           # marks also fill unknown cells
    - name: inflation_layer      # always combined last: inflates bumper marks too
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
