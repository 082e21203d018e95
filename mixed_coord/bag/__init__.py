"""Bags: MCAP writing (crash-safe), reading (also of killed writers), Result conversion, analysis, replay.

- :mod:`.types`: the rosbags typestore with the mixed_coord_msgs interfaces;
- :mod:`.writer`: :class:`~.writer.BagWriter`, the rosbag2/MCAP writer the supervisor records with;
- :mod:`.reader`: :func:`~.reader.open_bag`, :func:`~.reader.bag_info`;
- :mod:`.convert`: :func:`~.convert.result_to_bag`, :func:`~.convert.bag_to_result`;
- :mod:`.analyze`: :func:`~.analyze.analyze_bag`;
- :mod:`.replay`: :func:`~.replay.replay` (the only module that imports rclpy, lazily).

Importing this package imports none of them (nor rosbags, mcap or rclpy).
"""
