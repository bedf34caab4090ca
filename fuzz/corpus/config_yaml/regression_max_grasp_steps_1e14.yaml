decision: {max_grasp_steps: 100000000000000}
