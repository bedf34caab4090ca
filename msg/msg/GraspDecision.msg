# A decision about a grasp: early (posterior above the threshold long enough) or at grasp end.
std_msgs/Header header
# The grasp decided.
uint64 grasp_id
# The most probable taught class ("" with no class taught) and its posterior probability.
string label
float64 confidence
# True when the classifier passes: the grasp is novel or the confidence is below the threshold.
bool passed
# True for the early decision, made before the grasp ended; false for the decision at its end.
bool early
# True when the grasp looks like an object not yet taught: new_probability is at least the
# confidence (always with no class taught), or its novelty z-score is above
# decision.novelty.threshold.
bool novel
# Posterior probability that the grasp is of an object not yet taught.
float64 new_probability
# Observations seen when the decision was made.
uint32 steps
