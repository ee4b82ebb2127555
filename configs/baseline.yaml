# navstack stack config: the baseline stack, costmap from the occupancy map only.
#
# Nav2 style: the costmap names its layers in order; each entry has a unique `name`, a
# registered `type` (entry-point group `navstack.layers`) and that layer's parameters.
# Optional per layer: `enabled` (true) and `combination` (max | max_skip_unknown | overwrite |
# true_overwrite, as Nav2's CostmapLayer; the layer's own default when left out: true_overwrite
# for static, max for the others). Keys left out take their defaults; an unknown key is
# an error that suggests the nearest valid one. Units: metres, seconds, radians.

costmap:
  robot_radius: 0.275        # circular footprint; the inflation layer's inscribed radius
  update_frequency: 5.0      # Hz
  plugins:
    - name: static_layer
      type: static
      track_unknown_space: true    # unknown map cells stay NO_INFORMATION (255)
    - name: inflation_layer        # always combined last
      type: inflation
      inflation_radius: 0.55
      cost_scaling_factor: 10.0    # 252 * exp(-k * (d - inscribed_radius))
      inflate_unknown: false
      inflate_around_unknown: false

planner:                     # navstack.planning.dijkstra.PlannerParams (optimal 8-connected A*)
  tolerance: 0.25            # goal tolerance
  # algorithm: astar         # the default; 'dijkstra' plans with scipy's search (same costs)
  allow_unknown: true

controller:                  # navstack.planning.dwa.DwaParams (DWB names)
  sim_time: 1.7
  max_vel_x: 0.5
  max_vel_theta: 1.5
  xy_goal_tolerance: 0.2

smoother:                    # navstack.planning.smoother.SmootherParams, [v, omega] pairs
  max_velocity: [0.5, 1.5]
  max_accel: [1.0, 3.0]
  max_jerk: [5.0, 15.0]

behavior:                    # navstack.behavior.BehaviorParams
  backup_distance: 0.3
  max_recoveries: 6
