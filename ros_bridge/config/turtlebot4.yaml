# comet_planner on the TurtleBot 4 (Create 3 base) on Jazzy: /cmd_vel as TwistStamped. 0.46 m/s outside safe mode;
# set robot_profile: turtlebot4_safe when the Create 3 runs in safe mode (0.31 m/s).
# Limits and the command topic/type come from the comet-opt robot profile
# (comet_opt.models.profiles); a limit > 0 here overrides the profile. docs/ros.md lists every
# parameter; the node refuses to start on an unknown or invalid one and names it.
comet_planner:
  ros__parameters:
    robot_profile: turtlebot4
    planner: dwa-comet          # or mpc-comet (comet_opt.planners)
    solver: exact
    rate: 20.0                  # Hz (Nav2's controller rate)
    trigger: timer              # or odometry (plan on each odometry message)
    odom_topic: odom
    goal_topic: goal_pose       # in the odometry frame (no tf2 in the node)
    people_source: pose_array   # or rgbd (perception inside the node) or none
    people_topic: people
    estop_topic: emergency_stop
    markers_topic: comet/markers
    status_topic: diagnostics
    frame_id: odom
    odom_timeout: 0.5           # s
    people_timeout: 1.0         # s
    goal_tolerance: 0.3         # m (SPEC §7 success radius)
    max_deviation: 1.5708       # rad: CoMet looks ahead only
    person_radius: 0.3          # m
    comet:
      # SPEC constants (comet_opt.core.params.CometParams): SPEC's defaults, t_h and the
      # constraint spelled out. Inflation 0.5 m and sensing_x_min 0.5 m too: DWA's navigation
      # function round standing people has no stall in front of a standing group (docs/ros.md).
      t_h: 1.0
      constraint: endpoint
    tracker:
      gate: 0.8                 # m
      alpha: 0.6
      beta: 0.4
      max_age: 1.0              # s
