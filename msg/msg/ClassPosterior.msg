# The posterior over known classes after one observation of a grasp (paper eq. 17).
std_msgs/Header header
uint64 grasp_id
uint32 step
string[] classes
float64[] probabilities
# Cumulative log-likelihood of the grasp so far under each class's expert (eq. 18).
float64[] log_likelihoods
string best_class
float64 confidence
bool decided
float64 novelty
