# A ROS bag as a dataset: ROS 1 .bag, a ROS 2 bag folder (sqlite3 .db3 or .mcap), or a bare .db3 / .mcap file.
defaults:
  - /schema/dataset@_here_: bag # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: bag
root: ${paths.data_dir}/bags # a relative dataset.path is read under this folder
path: recording.bag # the bag: file.bag, a ROS 2 bag folder, file.db3 or file.mcap (absolute, or under root); or a list of them, or a folder of them
topics: # null: found by message type when the bag holds exactly one of each kind
  colour: null # sensor_msgs/Image rgb8, bgr8, mono8 or CompressedImage jpeg / png
  depth: null # sensor_msgs/Image 16UC1 (millimetres) or 32FC1 (metres), or CompressedImage compressedDepth
  camera_info: null # sensor_msgs/CameraInfo; null: the only one, or the one beside the colour topic
max_dt: 0.02 # colour and depth pair by the nearest header stamp within this many seconds (TUM's rule)
splits: # [start, end) in seconds from each file's first message (end null: to the end), or a list of path's files read whole ([a.bag, b.bag]); set them apart for a protocol
  train: [0.0, null]
  val: [0.0, null]
  test: [0.0, null]
frame_step: 1 # keep every n-th paired frame (consecutive frames at 30 Hz are near duplicates)
pose_topic: null # camera poses (regime.video.poses=given): a nav_msgs/Odometry or tf2_msgs/TFMessage topic (/tf, with /tf_static); null: no poses (never guessed)
pose_frames: null # [parent, child]: the child's pose in the parent, chained through the tf tree, e.g. [map, camera_color_optical_frame]; null: an Odometry's own frames (a tf topic needs them)
pose_frame_convention: optical # the child frame's axes: optical (x right, y down, z forward: ROS's *_optical_frame) or body (REP 103: x forward, y left, z up)
pose_max_gap: 0.1 # seconds: a pose is interpolated (linear, slerp) between two pose messages at most this far apart; frames without one are dropped
intrinsics: null # [fx, fy, cx, cy] at the bag's resolution, used as they are; null: the CameraInfo topic (undistorted)
height: 240 # network input (divisible by 8)
width: 320
min_depth: 0.001 # evaluation (and loss) caps in metres
max_depth: 10.0
crop: null # no evaluation crop
crop_fractional: false
batch_size: 12 # the paper's batch size
eval_batch_size: 12
num_workers: 4 # loader processes (each opens the bag once)
hflip: true # random horizontal flip in training (updates K)
labelled_fraction: 1.0 # of the training split, the part whose depth trains (its first frames); the rest is unlabelled
unlabelled: null # extra frames without depth: a folder of images, a video file or a ROS bag (T's tensor stage and kd read them)
unlabelled_topic: null # a bag given as unlabelled: its colour topic (null: the bag's one colour topic)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence; a bag: null takes its CameraInfo
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
skip_corrupt: false # true: skip (and count in the log) corrupt training samples instead of failing
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
