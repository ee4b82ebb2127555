# Fig. 1 of the paper: an office where a row of four-legged tables stands between start and
# goal. The 2D laser sees only the legs, so a planner on the occupancy map drives under a table
# and hits its top; with the learned layer it goes around.
name: fig1_office
world: {name: fig1_office}
map: {source: exploration, seed: 0}
start: [1.5, 3.5, 0.0]
goal: [7.5, 3.5]
config: ../configs/baseline.yaml
runs: 1
seed: 0
time_limit: 120.0
control_rate: 10.0
