# Parameters of the motion-cueing node (executable `cueing`), SI units.
# Start:  ros2 run hexapod_flightbridge cueing --ros-args --params-file cueing.yaml
# The washout itself is in config/cueing/<design>.yaml of the repository; any
# field of that file can be overridden here as washout.<field>, written as in
# the file (with units), e.g. the tilt-rate limit below.
cueing:
  ros__parameters:
    design: miniature             # design file or bundled design name (the same for every node)
    cueing_file: ""               # washout parameter file or name; empty: the design's name
    rate: 120.0                   # Hz, fixed step of the washout
    frame_id: base
    start_neutral: true           # start at home, fade in once flight/state arrives
    max_catch_up: 0.25            # s of missed steps run at once after a late timer
    diagnostics_period: 1.0       # s of wall-clock time (also with use_sim_time)
    # washout:
    #   air:
    #     tilt:
    #       rate_limit: 3 deg/s
