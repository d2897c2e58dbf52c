"""Message layer of the suite: one module per idea, none of them spins a node.

topics (names, types, QoS), protocol (marker labels and ids, frames, mat layout),
definitions (ros2msg schema text, message classes), convert (numpy <-> messages),
marker_cdr (MarkerArray CDR without rclpy objects), cdr (exact-length serialization),
validate (the contract's bad-input rules, StampGuard), mcap_io (BagWriter, BagReader, repair),
samples (one valid message per topic family), bench_io (write/read throughput).
"""
