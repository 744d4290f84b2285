# Parameters of the dialoc_ros localizer node, every one with its default.
# Start with: ros2 run dialoc_ros localizer --ros-args --params-file <this file>
# or: ros2 launch dialoc_ros localizer.launch.py (which passes the installed copy).
# "/**/dialoc_localizer" matches the node in any namespace.
/**/dialoc_localizer:
  ros__parameters:
    # Read-only: fixed at start-up.
    lifecycle: false              # true: a managed node, configured/activated by a manager
    checkpoint: default           # a DiaLoc checkpoint file; "default" is the bundled one
    device: cpu                   # cpu, cuda, cuda:N or auto
    text_precision: int8          # text encoder: int8 or fp32 (DEFAULT_TEXT_PRECISION)
    runtime: auto                 # auto (ONNX Runtime where installed), onnxruntime or torch
    map_source: auto              # auto, grid (map) or image (map_image)
    map_transient_local: true     # subscribe to map and map_image as transient_local
    # May be changed while running (ros2 param set).
    frame_id: map                 # the outputs' frame when the map's header has none
    top_k: 5                      # distinct waypoint hypotheses on ~/hypotheses (1..100)
    waypoint_spacing: 2.0         # m between grid waypoints when no waypoints come (0.1..50)
    hypothesis_separation: 5.0    # m between two hypotheses (0..50; the acc5 radius)
    map_image.resolution: 0.05    # m per pixel of map_image (1e-4..100)
    map_image.origin: [0.0, 0.0, 0.0]   # [x, y, yaw] of map_image's bottom-left pixel
    max_pending_turns: 1000       # turns kept waiting; past it the oldest is dropped, counted
    waypoints_wait_s: 1.0         # s turns wait for a new map's waypoints (0..60)
    decode: acc5                  # belief to pose: argmax, acc5, le or capped (DEFAULT_DECODE)
    free_space_only: true         # restrict the belief to free space before the pose
    confidence_radius: 5.0        # m around the pose whose belief mass is ~/confidence
    overlay_max_side: 1024        # px: a larger map's ~/heatmap_overlay is scaled down (0: as is)
    initialpose.publish: false    # hand the pose to AMCL on /initialpose once confident
    initialpose.min_confidence: 0.5   # confidence at which the pose is handed over (0..1)
    initialpose.min_move: 2.0     # m the pose must move before it is handed over again
