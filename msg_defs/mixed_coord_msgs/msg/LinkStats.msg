# Counters of one directed communication link sender -> receiver, kept by
# the delay relay.
#
# header.stamp    : simulation time of this report (s).
# header.frame_id : empty (no spatial meaning).
std_msgs/Header header

# Receiving robot id (1-based).
uint32 receiver
# Sending robot id (1-based).
uint32 sender

# Messages delivered to the receiver so far.
uint64 delivered
# Messages lost on the link (loss model) so far.
uint64 dropped
# Messages refused (stale, out of order or malformed) so far.
uint64 rejected

# Delay of the most recently delivered message, arrival - stamp (s).
float64 last_delay_s
