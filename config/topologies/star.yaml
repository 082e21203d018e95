# Topology 4 of the paper study (docs/paper-study.md): star.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: star
robots: 4
edges:
  - [1, 2]
  - [1, 3]
  - [1, 4]
