# Formation metrics of the whole fleet at one sample, published by the
# supervisor (see mixed_coord/core/metrics.py for the definitions).
#
# header.stamp    : sample time t_k = k * Ts (simulation time, s).
# header.frame_id : "map" (world frame, REP-103: x east, y north).
std_msgs/Header header

# Sample index k (t_k = k * Ts).
uint64 sample_index

# Running formation performance over the samples received so far (m):
# P_T^form = sum_{i<j} sqrt((1/l) sum_{k'=0}^{k} delta_ij(k')^2), l = k + 1.
float64 p_form

# Robot pairs (i, j), 1-based robot ids, i < j; the three arrays have equal
# length.
uint32[] pair_i
uint32[] pair_j
# Distance error of each pair at this sample (m):
# delta_ij = |p_i - p_j| - |(x_i, y_i) - (x_j, y_j)|, p = reference positions.
float64[] pair_distance_errors

# Lyapunov function V = sum_i e_i^T e_i with e_i = (e_x, e_y, e_theta)
# (m^2 and rad^2 summed, as in the paper).
float64 lyapunov_v
# Coupling power phi = -sum_i e_i^T c_i with c_i = (c_x, c_y, 0) (m^2/s);
# zero without delay.
float64 coupling_power

# Number of samples l that p_form accumulates.
uint32 samples
