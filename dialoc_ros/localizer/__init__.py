"""The localizer: a DiaLoc session over one map and one dialog, and map inputs; no ROS."""

# The rule that turns the belief into the pose, for the node, dialoc localize, bag replay and
# demo alike (one of dialoc_ros.data.scoring.DECODERS): change it here. Kept in this light module
# so that the CLI can show it without importing torch.
DEFAULT_DECODE = 'argmax'
