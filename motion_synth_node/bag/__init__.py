"""rosbag2 tools: export clips as bags, replay and score bags offline, play and record live."""
