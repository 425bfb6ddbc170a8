"""Robot log formats: ROS1 .bag, ROS2 .db3 and .mcap through rosbags, and frame folders."""
