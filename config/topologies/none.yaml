# Topology 7 of the paper study (docs/paper-study.md): none.
# Undirected edges; gains default to the scenario's coupling.k_x / k_y.
schema_version: 1
name: none
robots: 4
edges: []
