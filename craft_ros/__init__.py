"""craft_ros core: pure logic for stage-aware (SRP/PIP) manipulation data.

Nothing in this package imports rclpy or PyBullet.
"""

__version__ = "0.1.0"
