"""The simulated vehicle.

MJCF model and mixer, the one frame boundary, plant effects, sensors, camera, disturbances.
"""
