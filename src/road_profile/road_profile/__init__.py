"""Road profiles: bump, sinusoid and ISO 8608 random roads (ROS-free core) and the road node."""
