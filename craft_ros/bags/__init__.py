"""Episode bags: rosbag2 directories (metadata.yaml + MCAP) written and checked with rosbags."""
