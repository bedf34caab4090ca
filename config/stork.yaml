# stork configuration: shared by `stork evaluate`, `stork replay` and the ROS 2 node.
# Every key is optional; a missing key takes the value shown here.

# The hand: which joints and tactile patches make an observation, in observation order. An
# observation is the joint values, then 5 moments (mean, std, skewness, max, min) of each
# patch's pressures: 9 + 5 x 5 = 34 values for the iCub right hand. Any hand fits: any number
# of joints (zero too), any number of patches (fingertips, palm, pads), each of any number of
# taxels from 1 (one taxel: its pressure as mean, max and min, 0 spread and skewness). Saved
# experts record the profile (name, joints, patches and taxel counts) and do not load under
# another. config/three_finger.yaml is a second profile.
hand:
  name: icub_right_hand
  # Joints taken by name from /joint_states (iCub right hand: joints 7-15).
  joints: [r_hand_finger, r_thumb_oppose, r_thumb_proximal, r_thumb_distal,
           r_index_proximal, r_index_distal, r_middle_proximal, r_middle_distal, r_pinky]
  # Patches by name in /tactile_states (TactileState.sensors[].name).
  patches: [thumb, index, middle, ring, little]
  # Taxels of each patch: one value for every patch, or one per patch.
  taxels: [12]
  # Raw-taxel convention of each patch (inverted or compensated, as features.taxel_convention):
  # [] = features.taxel_convention for every patch, or one value for all, or one per patch.
  conventions: []
  # For the labelling station and the RViz markers only (no part of the observation or of a
  # saved model's profile; set in the file, not as ROS parameters):
  # The pressures each patch's heat map spans, [low, high]: [] = the lowest to the highest
  # pressure seen so far on that patch, or one range for all, or one per patch (e.g. [[0.0, 40.0]]).
  pressure_ranges: []
  # Where each patch's taxels sit, one [x, y, z] per taxel in metres in the patch's frame (the
  # station draws them there, seen along the axis they spread least on): [] = a grid, or one
  # list for all, or one per patch. The iCub fingertip: the taxel centres IIT publishes for its
  # FTx2 fingertip (github.com/icub-tech-iit/electronics-boards-public, sensor-boards/ftx2;
  # about 0.5 mm), in taxel order; origin on the rotation axis of the fingertip's support, x
  # along the finger (the tip at -20.9 mm), y out of the pad, z across it.
  taxel_positions:
    - [[-0.0103, 0.0022, -0.0038], [-0.0103, 0.0044, 0.0], [-0.0103, 0.0022, 0.0038],
       [-0.0125, -0.0014, 0.0044], [-0.0125, -0.0014, -0.0044],
       [-0.0141, 0.0022, 0.0038], [-0.0141, 0.0044, 0.0], [-0.0141, 0.0022, -0.0038],
       [-0.0187, 0.0016, -0.0025], [-0.0187, 0.00315, 0.0], [-0.0187, 0.0016, 0.0025],
       [-0.0209, 0.0, 0.0]]

features:
  # How a raw taxel reading maps to pressure:
  #   inverted:    pressure = taxel_full_scale - raw (the iCub dataset and the shipped bags:
  #                0-255, lower = more pressure)
  #   compensated: pressure = raw (the iCub compensated skin port: 0 = no pressure)
  taxel_convention: inverted
  taxel_full_scale: 255.0
  # Observations relative to the grasp's first one (o_t - o_first): loses the initial hand
  # shape, gains robustness to sensor drift.
  differenced: false
  # Optional fixed-range normalisation (encoders and pressures mapped by their range to about
  # [0, 1], std by the pressure range, skewness unchanged). The expert length scales below are
  # for unnormalised features: scale them with the ranges if you turn this on.
  # normalisation: {encoder_range: [0.0, 90.0], pressure_range: [0.0, 255.0]}
  normalisation: null

# The STORK-GP expert every new class gets (input and output: the hand's observation; input_dim
# and output_dim follow the hand and need not be written).
# The paper's classifier settings (docs/algorithm.md §5) except the noise: rho follows the
# paper's convention. noise_variance is each expert's observation noise variance; the paper's
# sigma = 0.01 read as a variance of 1e-4 makes each expert's predictive variance far smaller
# than its real one-step errors (docs/benchmarks.md, "Noise variance"). The value is chosen from
# 0.01, 0.1 and 1 together with decision.tail_dof, by the log loss of the true class (normal and
# differenced streams), on trials 1-10 and on trials 11-20 separately (seeds 1001-1030, the
# new-object hypothesis disabled, novelty threshold 2), and both choose it; the figures are
# reported on the other half (docs/benchmarks.md, "A fair protocol", has the commands).
expert:
  tau: 5
  capacity: 500
  length_scales: [100.0]   # one shared value, or one per observation value (ARD)
  rho: 0.99
  signal_variance: 1.0
  noise_variance: 0.1
  novelty_eps: 1.0e-4
  # The copy of each expert's model that predictions read: f32 (C and alpha rounded to single
  # precision, every sum of more than four products in double: half the bytes; that no decision
  # changes on the shipped data is checked by scripts/precision_proof.sh, docs/benchmarks.md,
  # "Predictions in single precision") or f64 (the reference's arithmetic).
  # Training is in f64 either way. Fixed while the node runs (each expert's copy is built from
  # its training state, which stays in its model file); with f32 an expert in memory also keeps
  # neither its basis nor alpha in double precision.
  prediction_precision: f32

decision:
  # A grasp whose top posterior ends below this is a "pass" (paper: 0.99).
  confidence_threshold: 0.99
  # An early decision once one class has stayed at or above the threshold this many steps.
  early_decision_steps: 2
  # How each step's log-likelihoods weigh in the posterior (docs/algorithm.md §6.1):
  #   fitted: heavy-tailed outputs (tail_dof), scaled by an inverse temperature fitted to the log
  #           loss of the true labels of the grasps labelled so far (eq. 18 counts 34 correlated
  #           outputs and every step as new evidence, so at full weight every grasp ends at a
  #           confidence of 1.000, right or wrong: docs/benchmarks.md, "Calibration");
  #   paper:  Gaussian outputs at full weight, eq. 17-18 as the paper.
  likelihood: fitted
  # With likelihood: fitted, each output's one-step error is Student's t with this many degrees
  # of freedom (scale: the expert's predictive variance), so one output a grasp throws far off
  # costs a few nats, not its squared error over the variance; in (0, 1e6], 1e6 all but the
  # Gaussian of eq. 18. The value is chosen from 1, 2, 4, 8 and 1e6 together with
  # expert.noise_variance, on the same two splits (docs/benchmarks.md, "A fair protocol").
  tail_dof: 1.0
  # Observations kept per grasp to learn from (60 s at 10 Hz).
  max_grasp_steps: 600
  # Eq. 18 with a variance per output: add to each expert's shared predictive variance its mean
  # squared one-step error per output on its own past grasps (scored before learning them),
  # estimated from calibration_prior_steps pseudo-steps of zero error plus the real ones.
  # false: the shared variance alone, as the paper. It stays false because the two choosing
  # splits of expert.noise_variance disagree on it: trials 11-20 would turn it on, trials 1-10
  # not (docs/benchmarks.md, "A fair protocol").
  calibrated_variance: false
  calibration_prior_steps: 100.0
  # An object not yet taught is a hypothesis of the filter beside the taught classes
  # (docs/algorithm.md §6.5): its prior alpha / (n + alpha) after n labelled grasps, alpha
  # fitted to how many labels named a new class; its likelihood that of a model knowing no
  # object (the next observation where the last one was, each output give or take spread times
  # its mean squared one-step change over the labelled grasps). A grasp is novel (and passed)
  # when that hypothesis is at least as probable as the best class, or when the novelty z-score
  # below is above its threshold. enabled: false keeps the posterior over the taught classes
  # only, as the paper. spread is chosen on trials 1-10 and on trials 11-20 (seeds 1001-1030,
  # normal streams): the highest recall of new objects with at most 3% of known grasps flagged
  # on either (docs/benchmarks.md, "Choosing the spread and the threshold", has the commands).
  new_object:
    enabled: true
    spread: 50.0
  # Skip the experts of classes so far behind the best class that, even at their best possible
  # steps, they hold less than e^-14 of its probability (an idle expert does nothing, a screened
  # one predicts only its mean), and catch a skipped expert up when its bound comes closer
  # (docs/algorithm.md §6.6): the same decisions as every expert at every step and a posterior
  # within 1e-6 of it. false: every expert predicts at every step. A change applies from the next
  # grasp.
  prune: true
  # The novelty z-score published with every posterior: how many robust standard deviations
  # (1.4826 MAD, at least min_sd nats per step) the best class's mean per-step log-likelihood
  # lies below the median of every class's own grasps scored before learning them
  # (docs/algorithm.md §6.2), once min_history of those exist; 0 before. A grasp above the
  # threshold is flagged novel, and passed. The threshold is chosen after the spread, on the same
  # splits: the highest recall of objects never taught (--unknown-classes 3) with at most 3% of
  # known grasps flagged in every choosing run, with and without unknown classes
  # (docs/benchmarks.md, "Choosing the spread and the threshold").
  novelty:
    min_history: 3
    min_sd: 1.0
    threshold: 3.5

# The ROS 2 node (`stork node`).
node:
  namespace: ""            # "" = the root; e.g. /right_hand
  # A tactile message is paired with the joint state closest to it in time, if at most this far (s);
  # otherwise the step is dropped and counted.
  sync_tolerance: 0.05
  sensor_qos: best_effort  # best_effort (sensor data) or reliable
  # The type of /tactile_states: stork_msgs/msg/TactileState or, the same fields under the
  # tactile_toolbox name, tactile_msgs/msg/TactileState.
  tactile_type: stork_msgs/msg/TactileState
  # Where learned experts live; "" = $XDG_DATA_HOME/stork/models, else ~/.local/share/stork/models.
  model_dir: ""
  finished_grasps_kept: 16  # finished grasps that can still be labelled
  diagnostics_period: 1.0   # s
  # A managed node (lifecycle_msgs): it starts unconfigured and is configured, activated,
  # deactivated, cleaned up and shut down through stork/change_state, as a lifecycle manager
  # drives it. false: it opens its model directory and takes input from the start.
  lifecycle: false
  # Frame of the text marker (best class, confidence, new object) on stork/markers; taxel
  # markers are drawn in each patch's frame, named after the patch.
  marker_frame: base_link
  # /diagnostics reports ERROR when no sensor message (joint or tactile state) has arrived for
  # this long (s, > 0; counted from the node's start until the first one).
  sensor_timeout: 5.0
  # Stamps: one further ahead of the node's clock than future_stamp_tolerance (s) is refused.
  # A topic whose stamps jump back (a clock stepped back, a driver restarted its time base)
  # follows the new time base at the stamp_reanchor_after-th message in a row that agrees on it
  # (the ones before are refused; a grasp begun on the old time base ends there, decided from
  # what it has).
  future_stamp_tolerance: 1.0
  stamp_reanchor_after: 3
  # Grasp boundaries from the sensors instead of /stork/grasp_event: a grasp starts when the
  # highest taxel pressure reaches contact_threshold, and ends when it falls below
  # release_threshold or when no encoder moves more than still_tolerance (degrees) for
  # still_time (s; the paper's controller used 0.5 s).
  auto_grasp:
    enabled: false
    contact_threshold: 20.0
    release_threshold: 15.0
    still_time: 0.5
    still_tolerance: 0.5

# A fleet of nodes with the same hand that learn as one (docs/fleet.md): every label and forget
# of any node is a record on /stork_fleet/<name>/records (reliable, transient local), journalled
# and learned by every node, which writes it again for nodes that join later. Each class's
# expert is then the same, bit for bit, on every node holding the same records. The nodes must
# share the hand profile and the expert and feature settings.
fleet:
  enabled: false
  name: default            # one token: letters, digits, '_'
  # The name this node's records carry: "" = the node's fully qualified name (e.g.
  # /robot_a/stork). Each node of a fleet needs its own.
  origin: ""
  # Records each node's writer keeps for nodes that join later (at most 8192); beyond it, the
  # summaries bring what a node lacks.
  history_depth: 1000
  # Seconds between the summaries of what each node holds (0: none).
  summary_period: 5.0
