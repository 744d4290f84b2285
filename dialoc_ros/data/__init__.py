"""The data layer: WAY reader, scoring, baselines, synthetic benchmark; no torch or rclpy."""
