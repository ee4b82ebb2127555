# Five seeded start/goal pairs in a test-split office, on the map a 2D laser builds.
# Try it with each config: baseline (static map only), bumper, learned.
name: office_sampled
world: {category: office, seed: 200}
map: {source: exploration}
sampler: {min_distance: 3.0}
config: ../configs/baseline.yaml
runs: 5
seed: 0
time_limit: 90.0
