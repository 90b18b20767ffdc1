"""Obstacle sensing and estimation: the seeded sensor chain and the Kalman filter."""
