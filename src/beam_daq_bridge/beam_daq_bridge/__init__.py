"""Bridge between the real beam data acquisition hardware and the ROS graph."""
