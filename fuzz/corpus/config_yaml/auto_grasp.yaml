features:
  taxel_convention: compensated
  normalisation: {encoder_range: [0, 90], pressure_range: [0, 255]}
expert: {tau: 2, capacity: 8, length_scales: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34]}
decision: {confidence_threshold: 0.9, early_decision_steps: 3, max_grasp_steps: 100, likelihood: paper}
node:
  namespace: /left
  joint_names: [a, b, c, d, e, f, g, h, i]
  finger_names: [t, i, m, r, l]
  sensor_qos: reliable
  auto_grasp: {enabled: true, contact_threshold: 30, release_threshold: 10}
