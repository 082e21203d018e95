"""mixed_coord: coordinated trajectory tracking of mixed wheeled-robot fleets.

The ROS-free heart lives in :mod:`mixed_coord.core` (models, references,
formations, laws, delay line, topology and scenario loading, metrics); the
in-process simulator in :mod:`mixed_coord.sim`; ROS 2 nodes in
:mod:`mixed_coord.nodes`.
"""

__version__ = "0.1.0"
