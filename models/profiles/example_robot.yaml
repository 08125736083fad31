# An example user profile for load_profile_yaml (comet_opt.models.profiles).
name: example_robot
max_v: 0.5          # m/s
max_omega: 1.5      # rad/s
max_accel: 0.5      # m/s^2
max_alpha: 2.0      # rad/s^2
radius: 0.2         # m
cmd_topic: /cmd_vel
cmd_type: TwistStamped
source: "example values, not a real robot"
max_reverse: 0.1    # m/s (optional; default 0: never reverse)
