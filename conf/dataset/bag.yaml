# A ROS bag as a dataset: ROS 1 .bag, a ROS 2 bag folder (sqlite3 .db3 or .mcap), or a bare .db3 / .mcap file.
defaults:
  - /schema/dataset@_here_: bag # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: bag
root: ${paths.data_dir}/bags # a relative dataset.path is read under this folder
path: recording.bag # the bag: file.bag, a ROS 2 bag folder, file.db3 or file.mcap (absolute, or under root)
topics: # null: found by message type when the bag holds exactly one of each kind
  colour: null # sensor_msgs/Image rgb8, bgr8, mono8 or CompressedImage jpeg / png
  depth: null # sensor_msgs/Image 16UC1 (millimetres) or 32FC1 (metres), or CompressedImage compressedDepth
  camera_info: null # sensor_msgs/CameraInfo; null: the only one, or the one beside the colour topic
max_dt: 0.02 # colour and depth pair by the nearest header stamp within this many seconds (TUM's rule)
splits: # [start, end) in seconds from the bag's first message (end null: to the end); set them apart for a protocol
  train: [0.0, null]
  val: [0.0, null]
  test: [0.0, null]
frame_step: 1 # keep every n-th paired frame (consecutive frames at 30 Hz are near duplicates)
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
unlabelled: null # extra frames without depth: a folder of images or a video file (T's tensor stage and kd read them)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
skip_corrupt: false # true: skip (and count in the log) corrupt training samples instead of failing
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
