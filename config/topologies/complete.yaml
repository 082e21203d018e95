# Topology 1 of the paper study (docs/paper-study.md): complete.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: complete
robots: 4
edges:
  - [1, 2]
  - [1, 3]
  - [1, 4]
  - [2, 3]
  - [2, 4]
  - [3, 4]
