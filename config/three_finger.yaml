# A three-finger hand: thumb, index and middle fingertips (12 taxels each) and two joints per
# finger, 6 + 3 x 5 = 21 values per observation. Every other key takes the value of
# config/stork.yaml. Its joints and fingertips are all iCub ones, so the iCub recordings give
# its data: `stork evaluate --config config/three_finger.yaml` and `stork dataset-to-bag
# --config config/three_finger.yaml` pick them out of the dataset, and a node started with this
# file takes exactly these from /joint_states and /tactile_states (hand.taxel_positions left
# out: the station draws each fingertip's taxels as a grid). For another hand, copy this file and
# name its joints and patches.
hand:
  name: three_finger
  joints: [r_thumb_proximal, r_thumb_distal, r_index_proximal, r_index_distal,
           r_middle_proximal, r_middle_distal]
  patches: [thumb, index, middle]
  taxels: [12]
  conventions: []
