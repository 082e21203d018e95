# All four robot models in one grid: fleets of unicycles (u), three-wheel
# omni robots (o), mecanum robots (m) and car-like robots (c) on the paper's
# figure-eight, x topologies x delays = 8 x 4 x 2 = 64 runs of the
# four-model example scenario (config/mixed-fleet.yaml: its input limits).
# Run it with `mixed-coord study mixed-models`.
schema_version: 1
name: mixed-models
base: ../mixed-fleet.yaml
mode: product
axes:
  - field: robots.types
    column: types
    values: [u-o-m-c, c-m-o-u, m-u-c-o, u-u-c-c, o-o-m-m, m-m-m-m, c-c-c-c, u-c-m-o]
  - field: communication.topology
    column: topology
    values: [complete, ring, star, none]
  - field: communication.tau_s
    column: tau
    values: [0.0, 0.1]
