# Robot i's report of one sample k to the supervisor, on the fleet's topic
# mixed_coord/sample_records (every robot writes it; reliable, transient
# local). The supervisor records it in the bag as the standard messages it
# stands for (/robot_<i>/odom, reference, cmd_vel, coupling and
# neighbour_errors) and draws /tf and the markers from it. In lock-step the
# record of sample k is also robot i's acknowledgement that k is finished.
#
# header.stamp    : sample time t_k = k * Ts (lock-step: simulated time, s).
# header.frame_id : frame of `pose` and `reference`: the world frame "map"
#                   (REP-105); for a controller_node whose robot reports
#                   odometry in a frame of its own (a driver's "odom" frame),
#                   that frame, which the controller takes as the world.
std_msgs/Header header

# Robot index, 1-based (robot_1, robot_2, ...).
uint32 robot_id
# Sample index k (t_k = k * Ts).
uint64 sample_index
# The robot's body frame, e.g. "robot_2/base_link" ("fleet_a/robot_2/base_link"
# in namespace /fleet_a): odometry child_frame_id and cmd_vel frame.
string child_frame_id
# Frame of `coupling`: the robot's body frame (non-holonomic models) or "map".
string coupling_frame_id

# Pose at t_k: x, y (m) and the heading theta (rad, counter-clockwise,
# unwrapped: not reduced to (-pi, pi]).
float64[3] pose
# Reference pose at t_k: x_r, y_r (m), theta_r (rad).
float64[3] reference

# False at the last sample (k = N), which has no command: twist and coupling
# are zero then.
bool commanded
# Body twist (u, s, r) applied over [t_k, t_(k+1)): linear x, linear y (m/s),
# angular z (rad/s).
float64[3] twist
# Coupling term (c_x, c_y) of the robot's law at t_k, in coupling_frame_id.
float64[2] coupling

# Every delivery (NeighbourErrors from the delay relay) the robot received
# since its previous record, as received (lock-step: exactly the one of
# sample k, possibly without entries).
NeighbourErrors[] received
