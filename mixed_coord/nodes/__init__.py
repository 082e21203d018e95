"""The ROS 2 graph: ``robot_node`` (one per robot), ``delay_relay`` and ``supervisor``.

Each runs as its own process (console scripts ``robot_node``,
``delay_relay``, ``supervisor``, or ``python -m mixed_coord.nodes.<name>``)
with ROS parameters; ``mixed-coord launch`` starts and stops the whole graph.
The nodes are thin: every number comes from the core (``RobotAgent``,
``DelayLine``, ``Inbox``, ``MetricsAccumulator``), so a lock-step run
reproduces ``mixed-coord run`` bit for bit.

Importing this package imports no rclpy (``validation``, ``processes`` and
``cdr`` are ROS-free); the node modules do. Every ROS name (topics, frames,
node names) is in :mod:`mixed_coord.core.topics`.
"""
