# Topology 2 of the paper study (docs/paper-study.md): path.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: path
robots: 4
edges:
  - [1, 2]
  - [2, 3]
  - [3, 4]
