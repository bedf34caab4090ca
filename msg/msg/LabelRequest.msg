# A request for a finished grasp's true label (answered through the stork/label service),
# published at the grasp's end when its decision is passed or novel.
std_msgs/Header header
# The grasp to label.
uint64 grasp_id
# The most probable taught class at the grasp's end ("" with no class taught) and its posterior
# probability.
string best_class
float64 confidence
# Posterior probability that the grasp is of an object not yet taught.
float64 new_probability
# True when the grasp looks like an object not yet taught: new_probability is at least the
# confidence (always with no class taught), or its novelty z-score is above
# decision.novelty.threshold.
bool novel
# True when the classifier passed: novel, or the confidence below the threshold.
bool passed
# Why the label is asked for: "new object" (novel) or "below the threshold".
string reason
