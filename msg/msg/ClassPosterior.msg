# The posterior after one observation of a grasp (paper eq. 17), over the taught classes and the
# hypothesis that the grasp is of an object not yet taught.
std_msgs/Header header
# The grasp the observation belongs to.
uint64 grasp_id
# Observations of the grasp so far, this one included.
uint32 step
# The taught classes, in the order of probabilities and log_likelihoods.
string[] classes
# Posterior probability of each taught class at this step; with new_probability they sum to 1.
float64[] probabilities
# Posterior probability at this step that the grasp is of an object not yet taught (1 with no
# class taught; 0 with decision.new_object.enabled false and a class taught).
float64 new_probability
# Cumulative log-likelihood of the grasp so far under each class's expert (eq. 18).
float64[] log_likelihoods
# The most probable taught class at this step ("" with no class taught) and its probability.
string best_class
float64 confidence
# Whether an early decision has been made in this grasp (at this step or before).
bool decided
# The running novelty z-score of the grasp against best_class at this step (0 before there is
# enough history to judge).
float64 novelty
