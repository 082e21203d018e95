# The scenario of docs/figures/fleet_view.png (docs/ros-graph.md, "What a viewer sees"): all four
# models, delayed links (tau 20 ms), fresh ones (1 <-> 2), a lossy (3 <-> 4) and a jittered (1 <-> 3) link,
# drop-after-age 60 ms, robot 2 driving away at t = 3..3.8 s. Fields not given take paper's values.
robots: {types: u-o-m-c}
models:
  carlike: {steering_max_rad: 0.7, v_max_mps: 1.0}
time: {steps: 900}
communication:
  topology: complete
  tau_s: 0.02
  link_tau_s: [{between: [1, 2], tau_s: 0.0}]
  link_channels:
    - {between: [3, 4], loss: {kind: bernoulli, p: 0.6}}
    - {between: [1, 3], jitter: {kind: uniform, max_s: 0.05}}
  stale: {policy: drop-after-age, max_age_s: 0.06}
  seed: 3
perturbations:
  - {kind: drive-away, robot: 2, start_step: 300, stop_step: 380, twist: [0.5, 0.0, 0.0]}
