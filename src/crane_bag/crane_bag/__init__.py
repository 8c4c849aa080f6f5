"""rosbag2-compatible MCAP bags without rclpy: written, split, checked, read, recovered."""
