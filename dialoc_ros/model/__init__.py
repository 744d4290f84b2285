"""The model layer: DiaLoc, LingUNet baselines, losses, training, evaluation; torch, no rclpy."""
