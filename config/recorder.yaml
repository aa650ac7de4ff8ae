# MCAP recorder parameters (ROS 2 params file).
# Rendered from the specs in kideepc_ros/core/config.py by
# `python -m kideepc_ros.core.render_params --write config/`: change a default or a description
# there, not here. Each entry: description, [ROS type], unit, allowed range.
recorder:
  ros__parameters:
    # bag directory to create; an existing path is an error, never overwritten; empty: runs/bag-<YYYYmmdd-HHMMSS>. [string] unit: -
    output: ""
    # the chunk in progress is written and fsynced at least this often: a SIGKILL loses at most that much. [double] unit: s; > 0.0
    flush_period: 1.0
    # extra topics to record besides the run's: 'name' (type discovered) or 'name:pkg/msg/Type'. [string[]] unit: -
    topics: []
