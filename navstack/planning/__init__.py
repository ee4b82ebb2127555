"""Planning: A* global planner, DWA local planner, ruckig velocity smoother."""
