"""The ROS-free core: geometry, models, references, formations, laws, delay line,
topology and scenario loading, metrics. Imports no rclpy, matplotlib or CLI code."""
