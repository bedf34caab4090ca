# One teaching (a labelled grasp) or tombstone (a forgotten class) shared by a fleet of stork
# nodes on /stork_fleet/<fleet.name>/records (reliable, transient local). Every node journals
# the records it receives, learns them, and writes them again for nodes that join later; each
# class's expert is its live teachings learned in the canonical order, by stamp then id.
uint8 TEACH=0
uint8 FORGET=1
# Fleet-unique record id: a version-4 UUID, 8-4-4-4-12 hexadecimal.
string id
# The node that made the record (its fully qualified name, or fleet.origin).
string origin
# The origin's id of the grasp labelled (0 for a tombstone).
uint64 origin_grasp
# Hybrid logical clock stamp: nanoseconds since the epoch, then a counter ordering equal ones.
uint64 stamp_ns
uint32 stamp_counter
# The hand profile's name, and its whole layout (joints, patches, taxel counts) as expert files
# record it: records of another layout are refused.
string hand_profile
uint8[] hand_layout
# TEACH or FORGET, and the class.
uint8 kind
string label
# The grasp (empty for a tombstone): observations, row after row of observation_size values.
uint32 observation_size
float64[] observations
# How well each class the origin knew explained the grasp (scored before learning it): steps
# scored, then per class its name, mean per-step log-likelihood, squared one-step errors
# (observation_size values each, one class after another), and its cumulative log-likelihood at
# each checkpoint (score_checkpoint_counts[k] values for class k, one class after another).
# score_bounded[k]: class k was skipped at the grasp's end (decision.prune): its mean and latest
# checkpoints are upper bounds and its squared errors, zeros, are not known.
uint32 scored_steps
string[] score_classes
float64[] score_mean_log_likelihoods
float64[] score_squared_errors
uint32[] score_checkpoint_counts
float64[] score_checkpoints
bool[] score_bounded
