# A decision about a grasp: early (posterior above the threshold long enough) or at grasp end.
std_msgs/Header header
uint64 grasp_id
string label
float64 confidence
# True when the confidence is below the threshold or the grasp is novel: the classifier passes.
bool passed
bool early
# True when the grasp looks like an object no expert knows.
bool novel
uint32 steps
