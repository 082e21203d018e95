# The study beyond the paper: the paper's grid (formations x robot types x
# topologies) with the consensus coupling beside the paper's, over delays
# tau in {0, 0.5 Ts, 5 Ts, 20 Ts, 50 Ts} and Bernoulli message loss in
# {0, 10 %, 30 %}: 2 x 7 x 7 x 2 x 5 x 3 = 2940 runs of the paper scenario.
# Run it with `mixed-coord study beyond`; REPORT.md states, per coupling,
# which of the paper's four claims hold, with the delay margins per topology.
schema_version: 1
name: beyond
base: paper
mode: product
report: beyond
axes:
  - field: reference.formation
    column: formation
    values: [{kind: triangle}, {kind: platoon}]
    labels: [triangle, platoon]
  - field: robots.types
    column: types
    values: [o-o-o-o, u-u-u-u, u-o-o-o, u-o-o-u, u-o-u-o, o-u-o-u, o-u-u-o]
    ids: [1, 2, 3, 4, 5, 6, 7]
    id_column: type_id
  - field: communication.topology
    column: topology
    values: [complete, path, ring, star, pairs, cross-pairs, none]
    ids: [1, 2, 3, 4, 5, 6, 7]
    id_column: topology_id
  - field: coupling.law
    column: coupling
    values: [paper, consensus]
  - field: communication.tau_s
    column: tau
    values: [0.0, 0.005, 0.05, 0.2, 0.5]   # 0, 0.5 Ts, 5 Ts, 20 Ts, 50 Ts
  - field: communication.loss
    column: loss
    values: [none, {kind: bernoulli, p: 0.1}, {kind: bernoulli, p: 0.3}]
    labels: [0.0, 0.1, 0.3]
