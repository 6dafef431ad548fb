"""Thin rclpy nodes; all real logic lives in craft_ros, sim_bridge and policies."""
