# The paper study's scenario (docs/paper-study.md), at its default grid point:
# types o-u-u-o, complete topology, triangle formation, tau = 0.
# Every field is shown; a scenario file only needs the fields it changes
# (missing fields take these values). Robots are numbered from 1.
schema_version: 1
name: paper
robots:
  types: o-u-u-o                    # robot 1..m: 'u' unicycle, 'o' three-wheel omni (or model names)
  initial_offsets_m:                # o_i added to p_i(0); heading theta_r,i(0)
    - [0.1, -0.1]
    - [-0.1, 0.1]
    - [0.1, 0.1]
    - [-0.1, -0.1]
  initial_heading: reference        # or a list of m headings in rad
models:
  unicycle:
    wheel_radius_m: 0.05            # differential-drive wheel view only
    track_width_m: 0.3
    v_max_mps: null                 # input limits (null: none); saturation keeps the twist's direction
    omega_max_radps: null
    wheel_speed_max_radps: null
  omni3:
    alpha_rad: 1.0471975511965976   # pi/3, wheel mounting angle (eq. 2 read in the body frame)
    L_m: 0.2                        # centre-to-wheel distance
    wheel_radius_m: 0.03
    wheel_speed_max_mps: null
time:
  ts_s: 0.01                        # sampling time Ts (zero-order hold, exact integration)
  steps: 6000                       # N: states at t_0..t_N, inputs at t_0..t_{N-1}
reference:
  path: {kind: figure_eight, a_m: 2.0, b_m: 1.0, period_s: 60.0, center_m: [0.0, 0.0]}
  formation: {kind: triangle}       # or {kind: platoon, lag_s: 2.0}
  omni_heading: zero                # omni robots: theta_r = 0 (the spec) or 'path'
gains:                              # section 4.1 (its second k_xui = 100 read as k_yu)
  unicycle: {k_x: 0.4, k_y: 100.0, k_theta: 0.5}
  omni: {k_x: 2.0, k_y: 1.0, k_theta: 1.0}
coupling:
  law: paper                        # c_a,i = sum_j k_a e_aj (e_ai - e_aj) / sqrt(1 + e_ai^2 + e_aj^2);
                                    # or consensus (k_a (e_ai - e_aj)), consensus-saturated (k_a s tanh(./s))
  sharing: as-measured              # or world-frame
  omni_injection: task-space        # or wheel (eq. 5 as printed)
  k_x: 0.06                         # gains of topology edges that give none
  k_y: 10.0
  saturation_m: 0.1                 # s of consensus-saturated
communication:
  topology: topologies/complete.yaml   # a file (relative to this one), a name (complete, ring, ...) or inline
  tau_s: 0.0                        # uniform delay; d = ceil(tau / Ts) samples
  link_tau_s: []                    # per-link overrides: {between: [i, j], tau_s: s} or {to: i, from: j, tau_s: s}
  jitter: null                      # extra delay per message: uniform {max_s}, shifted-exponential {shift_s, mean_s},
                                    # trace {delays_s: [...] | file: F, order: sample|replay}
  loss: null                        # bernoulli {p} or gilbert-elliott {p_good_bad, p_bad_good, loss_good, loss_bad}
  reordering: true                  # false: every link is FIFO
  seed: 0                           # seeds every link's jitter and loss (SeedSequence(seed).spawn(links))
  stale: {policy: hold, max_age_s: null}   # hold | drop-after-age (with max_age_s) | predict
  link_channels: []                 # per-link jitter/loss: {between: [i, j], jitter: ..., loss: ...}
perturbations:                      # drive-away: the robot applies a fixed body twist (u, s, r) instead of its law
  - {kind: drive-away, robot: 2, start_step: 1500, stop_step: 1700, twist: [0.5, 0.0, 0.0]}
  - {kind: drive-away, robot: 4, start_step: 3500, stop_step: 3700, twist: [0.5, 0.0, 0.0]}
safety:
  max_error_m: 100.0                # a position error above this stops the run as diverged
metrics:
  formation_pairs: all              # P_T^form over every pair (the spec) or the graph's edges
