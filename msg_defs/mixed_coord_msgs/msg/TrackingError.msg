# Tracking error of one robot at one sample, published by its robot node.
#
# header.stamp    : sample time t_k = k * Ts (simulation time, s).
# header.frame_id : frame in which (e_x, e_y) are expressed, e.g.
#                   "robot_2/base_link" for the body frame of robot 2 or
#                   "map" for the world frame (REP-105 names).
std_msgs/Header header

# Frame of (e_x, e_y): body frame of the robot or the world frame.
uint8 FRAME_BODY=0
uint8 FRAME_WORLD=1

# Robot index, 1-based (robot_1, robot_2, ...).
uint32 robot_id
# Per-publisher message counter, starts at 0, increments by one per message.
uint64 sequence
# Sample index k of the lock-step simulation (t_k = k * Ts).
uint64 sample_index

# Position error along x and y of the frame named by `frame` (m).
float64 e_x
float64 e_y
# Heading error theta_r - theta, wrapped to (-pi, pi] (rad, counter-clockwise).
float64 e_theta

# One of FRAME_BODY, FRAME_WORLD.
uint8 frame
