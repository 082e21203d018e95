# A mixed fleet of all four robot models on the paper's figure-eight:
# robot 1 a unicycle, 2 a three-wheel omni robot, 3 a mecanum robot, 4 a
# car-like robot, in the paper's formation, with the paper's gains and
# coupling, a 0.1 s delay on every link and realistic actuator limits.
# Everything not given here is the paper's (mixed-coord scenario show paper).
schema_version: 1
name: mixed-fleet
robots:
  types: u-o-m-c
models:
  unicycle: {v_max_mps: 1.0, omega_max_radps: 3.0}
  omni3: {wheel_speed_max_mps: 1.0}
  mecanum: {wheel_radius_m: 0.04, half_length_m: 0.15, half_width_m: 0.15, wheel_speed_max_radps: 25.0}
  # The car-like robot turns the unicycle law's (v, omega) into a steering
  # angle; with the paper's k_y = 100 it needs a wide steering range to come
  # back after a drive-away (0.7 rad: it never resettles; 1.0 rad: ~10 s).
  carlike: {wheelbase_m: 0.3, steering_max_rad: 1.0, steering_rate_max_radps: 4.0, v_max_mps: 1.0}
communication:
  tau_s: 0.1
