"""Vision on the down camera: floor, blurred camera, front end, odometry (docs/vision.md)."""
