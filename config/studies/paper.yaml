# The paper study (docs/paper-study.md, "The grid"): robot types x topologies x
# formations x delays = 7 x 7 x 2 x 2 = 196 runs of the paper scenario.
# Run it with `mixed-coord study paper` (or `mixed-coord study FILE`).
schema_version: 1
name: paper
base: paper                      # scenario: a built-in name or a file (relative to this one)
mode: product                    # every combination of the axes (or 'list' with 'runs:')
report: paper                    # add the paper's figures, tables and claim verdicts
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
  - field: communication.tau_s
    column: tau
    values: [0.0, 0.005]           # tau = 0 and tau = 0.5 Ts
