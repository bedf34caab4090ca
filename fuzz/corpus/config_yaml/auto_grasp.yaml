hand: {name: gripper, joints: [a, b], patches: [l, r, palm], taxels: [4, 4, 1], conventions: [compensated]}
features:
  taxel_convention: compensated
  normalisation: {encoder_range: [0, 90], pressure_range: [0, 255]}
expert: {tau: 2, capacity: 8, length_scales: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17]}
decision: {confidence_threshold: 0.9, early_decision_steps: 3, max_grasp_steps: 100, likelihood: paper}
node:
  namespace: /left
  sensor_qos: reliable
  auto_grasp: {enabled: true, contact_threshold: 30, release_threshold: 10}
