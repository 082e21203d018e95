# The exact state of one simulated robot (plant_node), published with every
# odom message of that node on its relative topic `plant_state`.
#
# nav_msgs/Odometry carries the heading as a quaternion, i.e. theta modulo
# 2 pi and rounded through sin/cos; this message carries the plant's state
# as it integrates it, so a lock-step run can be compared with the
# in-process engine bit for bit. Pose noise (pose_noise_m,
# heading_noise_rad) goes into the odom message only, never into this one.
#
# header.stamp    : time of the state. Lock-step: t_k = k * Ts (simulation
#                   time); real time: the plant node's clock when it
#                   integrated up to this state.
# header.frame_id : world frame of the pose, "map" (REP-105).
std_msgs/Header header

# Robot index, 1-based (robot_1, robot_2, ...).
uint32 robot_id
# Lock-step: the sample index k of the state (t_k = k * Ts; 0 is the initial
# state). Real time: a counter of the states published, from 0.
uint64 sample_index

# Pose in the world frame: position (m) and the unwrapped heading theta (rad,
# counter-clockwise; not reduced to (-pi, pi]).
float64 x
float64 y
float64 theta

# Body twist (u, s, r) the plant holds at header.stamp: linear.x (m/s),
# linear.y (m/s) and angular.z (rad/s) of the command it is applying (after
# the model's input limits), held until the next accepted command or the
# command watchdog changes it (zero-order hold). Lock-step: the twist it
# applied over [t_(k-1), t_k) (zero at k = 0).
float64[3] twist
