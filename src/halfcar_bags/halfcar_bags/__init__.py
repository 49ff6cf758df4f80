"""rosbag2 MCAP bags of the half-car: writing, reading, scanning, recovery, the message layouts."""
