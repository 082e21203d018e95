# Topology 6 of the paper study (docs/paper-study.md): cross-pairs.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: cross-pairs
robots: 4
edges:
  - [1, 3]
  - [2, 4]
