decision: {novelty: {min_sd: 0.5, threshold: -3}}
node: {diagnostics_period: 2.5, finished_grasps_kept: 4}
