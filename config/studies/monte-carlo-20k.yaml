# A 20 000-run Monte Carlo study, the size `mixed-coord bench --cluster` times
# a cluster at: the paper scenario (6000 steps) over random channels as
# monte-carlo.yaml (Gilbert-Elliott loss, reordering allowed), with five of the
# paper's robot types and topologies and two jitter bounds, every link
# jittered by up to 1 or 2 Ts: 2 x 5 x 5 x 2 x 2 = 200 grid points, each over
# 100 channel realisations (communication.seed 0..99): 20 000 runs.
# Run it with `mixed-coord study monte-carlo-20k --jobs N` or `--cluster ADDRESS`
# (results.csv only: the paper report needs the whole paper grid).
schema_version: 1
name: monte-carlo-20k
base: paper
mode: product
replicates: 100
axes:
  - field: reference.formation
    column: formation
    values: [{kind: triangle}, {kind: platoon}]
    labels: [triangle, platoon]
  - field: robots.types
    column: types
    values: [o-o-o-o, u-u-u-u, u-o-o-u, u-o-u-o, o-u-u-o]
    ids: [1, 2, 4, 5, 7]           # the paper's type ids
    id_column: type_id
  - field: communication.topology
    column: topology
    values: [complete, path, ring, star, none]
    ids: [1, 2, 3, 4, 7]           # the paper's topology ids
    id_column: topology_id
  - field: communication.tau_s
    column: tau
    values: [0.0, 0.005]           # tau = 0 and tau = 0.5 Ts, as the paper grid
  - field: communication.jitter
    column: jitter
    values: [{kind: uniform, max_s: 0.01}, {kind: uniform, max_s: 0.02}]
    labels: [0.01, 0.02]
  - field: communication.loss
    column: loss
    values: [{kind: gilbert-elliott, p_good_bad: 0.05, p_bad_good: 0.5}]
    labels: [gilbert-elliott]
