# Lock-step barrier acknowledgement: a node has finished sample k.
#
# header.stamp    : sample time t_k = k * Ts of the finished sample (s).
# header.frame_id : empty (no spatial meaning).
std_msgs/Header header

# Id of the acknowledging node (robot id 1..m for robots; see the README for
# the ids of the relay and the supervisor).
uint32 node_id
# ROS node name of the acknowledging node, e.g. "robot_2".
string node_name
# Sample index k that has been completed.
uint64 sample_index
