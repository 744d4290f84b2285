"""The ROS layer: message conversions, the localizer node, bags and replay (thin)."""
