"""Planning: the global planner (Dijkstra), path helpers, the DWA local planner, the ruckig
velocity smoother."""
