# Bag replay parameters (ROS 2 params file).
# Rendered from the specs in kideepc_ros/core/config.py by
# `python -m kideepc_ros.core.render_params --write config/`: change a default or a description
# there, not here. Each entry: description, [ROS type], unit, allowed range.
replay:
  ros__parameters:
    # bag directory to play. [string] unit: -; required (not empty)
    bag: ""
    # playback speed factor. [double] unit: -; > 0.0
    rate: 1.0
    # publish /clock with the bag time (receive times) while playing, instead of any recorded /clock. [bool] unit: -
    publish_clock: false
    # before playing, wait up to 10 s until every topic has at least this many subscribers (0: start at once). [integer] unit: -; >= 0
    wait_for_subscribers: 0
    # namespace the recorded topics are republished under (/odom -> /replay/odom), so a replay never drives a live robot; empty: the original names (explicitly); /clock from publish_clock stays /clock. [string] unit: -
    prefix: "/replay"
    # recorded topics to republish, by their original names (empty: all of the bag's). [string[]] unit: -
    topics: []
