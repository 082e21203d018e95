# The paper grid over random channels: every link jittered by up to 2 Ts
# (uniform, 0..0.02 s, reordering allowed) and lossy (Gilbert-Elliott: a
# good state that turns bad with probability 0.05 per message and recovers
# with 0.5, losing every message while bad: ~9 % loss in bursts), each grid
# point over 100 channel realisations (communication.seed 0..99):
# 2 x 7 x 7 x 2 x 100 = 19 600 runs. The report judges the paper's claims at
# the means over the realisations, with 95 % intervals; see docs/studies.md.
# Run it with `mixed-coord study monte-carlo --jobs N` or `--cluster ADDRESS`.
schema_version: 1
name: monte-carlo
base: paper
mode: product
report: paper
replicates: 100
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
    values: [0.0, 0.005]           # tau = 0 and tau = 0.5 Ts, as the paper grid
  - field: communication.jitter
    column: jitter
    values: [{kind: uniform, max_s: 0.02}]
    labels: [0.02]
  - field: communication.loss
    column: loss
    values: [{kind: gilbert-elliott, p_good_bad: 0.05, p_bad_good: 0.5}]
    labels: [gilbert-elliott]
