"""The localizer: a DiaLoc session over one map and one dialog, and map inputs; no ROS."""
