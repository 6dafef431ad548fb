"""PyBullet backend: the only package that knows the simulator."""
