"""Recordings in other tools' formats: Foxglove's well-known schemas (:mod:`.foxglove_mcap`) and ROS 2 bags
(:mod:`.rosbag2`)."""
