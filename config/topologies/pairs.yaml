# Topology 5 of the paper study (docs/paper-study.md): pairs.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: pairs
robots: 4
edges:
  - [1, 2]
  - [3, 4]
