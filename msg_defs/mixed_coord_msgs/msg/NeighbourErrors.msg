# What the delay relay delivers to one receiving robot: the neighbour error
# samples whose arrival time (sent at t_k, arriving t_k + tau_ij, compared in
# whole samples) has come, as of sample `sample_index`.
# In lock-step mode exactly one NeighbourErrors per receiver and sample is
# published (possibly with no errors): it doubles as the "all deliveries for
# this sample are in" marker. In real-time mode it is published when
# something arrives.
std_msgs/Header header          # stamp = t_n, the delivery sample time; frame_id unused
uint32 receiver                 # 1-based robot id of the receiving robot
uint64 sample_index             # n: the sample at which these became usable
TrackingError[] errors          # each with its own sender robot_id and sample_index
