"""DiaLoc for ROS 2: dialog-based localization on a map, turn by turn."""
