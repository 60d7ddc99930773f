# muc_ros node parameters: an ordinary ROS 2 parameter file.
#
#   muc-ros run --config muc_ros/config/muc.yaml               # 4 encoders + fusion, one process
#   muc-ros run --config muc_ros/config/muc.yaml --processes   # one process per node
#   ros2 run muc_ros encoder_node --ros-args -r __ns:=/cam0 --params-file muc_ros/config/muc.yaml
#   ros2 run muc_ros fusion_node --ros-args --params-file muc_ros/config/muc.yaml
#
# `muc-ros run` starts one encoder node per "/<namespace>/encoder_node" entry and the fusion node of
# the "/fusion_node" entry; wildcard entries ("/**/encoder_node") only hold shared values. Every
# parameter is read once at start (read-only); a bad value stops the node with exit status 2 and a
# message naming the parameter and the allowed values. Topic names are relative, so namespaces and
# remappings work. Times are seconds, rates Hz.

# ---- encoder nodes: one per camera namespace --------------------------------------------------------
# Topics (relative to the namespace): in  image (sensor_msgs/Image, any sensor_msgs/image_encodings
#   colour or mono format) or image/compressed (sensor_msgs/CompressedImage jpeg / png, with
#   image_transport: compressed), camera_info (sensor_msgs/CameraInfo: K, D, binning, ROI),
#   ground_truth (muc_msgs/BodyGroundTruth, simulated backend only), person_box
#   (geometry_msgs/PolygonStamped, box_source topic only); out view_estimate (muc_msgs/ViewEstimate,
#   header copied from the image), /diagnostics.
/**/encoder_node:
  ros__parameters:
    backend: simulated          # single-view encoder: simulated | smplerx | landmarks
                                #   simulated: reads ground_truth, pairs it with images by stamp
                                #   smplerx: needs checkpoint (licensed, user-supplied)
                                #   landmarks: needs mediapipe (requirements/landmarks.txt)
    checkpoint: ""              # encoder checkpoint file ("" = the backend's default, if it has one)
    device: cpu                 # torch device: cpu | cuda | cuda:<index>
    box_source: full_frame      # person box: full_frame (whole image) | topic (person_box topic)
    body_model_path: ""         # SMPL-X .npz for backends that pose a body ("" = embedded default)
    image_transport: raw        # raw: subscribe image (Image) | compressed: image/compressed (CompressedImage)
    camera_info_topic: camera_info  # CameraInfo paired with each image by nearest stamp ("" = none: the
                                #   backend assumes its field of view, said once in the log and diagnostics)
    camera_info_wait: 1.0       # seconds of images that wait for the first CameraInfo before going on without
    ground_truth_queue: 30      # simulated: images / ground truths held while waiting for a partner
    max_stamp_jump: 0.25        # an image that moves the stamps further waits for the next one: a lone
                                #   outlier is dropped, a confirmed jump back (bag loop) starts the camera over
    image_qos:
      reliability: best_effort  # image subscription: best_effort (sensor data) | reliable
      depth: 10                 # keep last N images
    qos:
      reliability: reliable     # view_estimate publisher + ground_truth subscription
      depth: 10

/cam0/encoder_node:
  ros__parameters:
    camera_id: cam0             # id of this camera, unique in the rig (required, non-empty)
/cam1/encoder_node:
  ros__parameters:
    camera_id: cam1
/cam2/encoder_node:
  ros__parameters:
    camera_id: cam2
/cam3/encoder_node:
  ros__parameters:
    camera_id: cam3

# ---- fusion node ------------------------------------------------------------------------------------
# Topics: in  the view_topics; out fused_body (muc_msgs/FusedBody), mesh (muc_msgs/BodyMesh), /tf,
#   markers (visualization_msgs/MarkerArray: mesh TRIANGLE_LIST, joints SPHERE_LIST, skeleton
#   LINE_LIST, in the reference camera's frame), /diagnostics (input rate per view topic, sets fused,
#   partial sets, fusion latency p50/p95, drops by reason). Output stamps are the synchronised set's
#   (the reference view's stamp when it is in the set, else the newest), never the clock's.
/fusion_node:
  ros__parameters:
    view_topics: [cam0/view_estimate, cam1/view_estimate, cam2/view_estimate, cam3/view_estimate]
    camera_ids: [""]            # expected camera id per view topic, same order; [""] = learn each
                                #   topic's id from its first 3 agreeing messages (others: dropped)
    reference_camera: ""        # camera whose optical frame the body is expressed in ("" = first)
    # synchronisation (muc_ros.sync: message_filters' ApproximateTime + partial sets)
    slop: 0.02                  # widest time spread of one set
    queue_size: 10              # views held per topic while waiting for a set
    min_views: 1                # fewest views a partial set may hold (1 .. number of view topics)
    max_wait: 0.1               # a view waits this long for the others, then a partial set is fused
    min_period: 0.02            # shortest gap between two frames of one camera (below the frame
                                #   period): a complete set goes out at once (0 = wait one frame)
    max_future: 1.0             # views stamped further ahead of the node's clock are dropped
    max_stamp_jump: 0.25        # a view that moves its camera's stamps further (ahead beyond the time
                                #   passed, or back) waits for the camera's next view: a lone outlier
                                #   is dropped, a confirmed jump back (bag loop, seek) starts over
    # load shedding
    max_message_size: 4194304   # bytes; larger views are dropped before decoding (drops.oversized)
    max_queue_delay: 0.5        # seconds; views that waited longer in the subscription queue are
                                #   dropped undecoded (drops.stale): a backlog is worked off at once
    fusion_queue: 10            # completed sets waiting for fusion; beyond, the oldest is dropped
                                #   (drops.overload): a burst leaves no backlog
    # fusion
    encoder: simulated          # encoder backend of the views: simulated | smplerx | landmarks; picks
                                #   the shipped fusion checkpoint for its tokens when fusion_checkpoint is ""
    fusion_checkpoint: ""       # fusion network checkpoint ("" = the one shipped for `encoder`)
    body_model_path: ""         # SMPL-X .npz ("" = the embedded default body model)
    fusion_mode: jrn+srn        # jrn+srn | jrn | median | average
    srn_rate: 0.0               # most SRN passes per second (betas / expression weights); the sets
                                #   between reuse each camera's last SRN logits (0 = every set)
    network_precision: auto     # auto | float32 | bfloat16 (auto: bf16 where the CPU has AMX / AVX-512 BF16)
    device: cpu                 # cpu | cuda | cuda:<index>
    # outputs
    mesh_rate: 15.0             # most BodyMesh messages per second (0 = off)
    marker_rate: 10.0           # most MarkerArray messages per second (0 = off)
    marker_face_stride: 1       # draw every N-th face in the markers (1 = full mesh)
    diagnostics_period: 1.0     # seconds between /diagnostics messages
    tf:
      enabled: true             # body_<id> on /tf (REP-155): hips' mid point, x forward, z up, in the
                                #   reference camera's optical frame (held while that camera is missing)
    hri:
      enabled: false            # ROS4HRI: /humans/bodies/tracked (hri_msgs/IdsList) and
                                #   /humans/bodies/<id>/joint_states (human_description's joints)
      lost_after: 1.0           # a body not fused for this long is dropped; the next gets a new id
    smoothing:                  # One-Euro filter on the fused parameters (less jitter, some lag)
      enabled: false
      min_cutoff: 1.0           # cut-off at rest, Hz: lower = smoother, more lag
      beta: 0.5                 # speed coefficient: higher = less lag in fast motion
      d_cutoff: 1.0             # cut-off of the speed estimate, Hz
    qos:
      reliability: reliable     # view subscriptions and the fused_body / mesh / markers publishers
      depth: 10
