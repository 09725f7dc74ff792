# KITTI raw as it ships (dates, drives, image_02/03, velodyne_points, per-date calibration) + monodepth2 splits.
defaults:
  - /schema/dataset@_here_: kitti # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: kitti
root: ${paths.data_dir}/kitti # the folder holding the date folders (2011_09_26/, ...)
splits: # monodepth2-format split files ('<date>/<drive> <frame> <l|r>'), relative to root
  train: splits/eigen_zhou/train_files.txt
  val: splits/eigen_zhou/val_files.txt
  test: splits/eigen/test_files.txt # the Eigen test split (697 frames); eigen_benchmark (652) for annotated
gt: velodyne # velodyne: raw scans projected with the calibration; annotated: the depth benchmark's PNGs
annotated_dir: data_depth_annotated # gt=annotated: folder (relative to root) with the benchmark's train/ and val/
image_ext: .png # extension of the image_02/03 files (.jpg if you converted them)
odometry_poses: null # KITTI odometry's poses folder (data_odometry_poses: dataset/poses/00.txt-10.txt): the camera poses of the raw drives of sequences 00-10, for regime.video.poses=given
intrinsics: null # [fx, fy, cx, cy] at native resolution; null: from P_rect_02/03 of the date's calibration
height: 192 # network input, Table V's 640x192 (320x96: height=96 width=320)
width: 640
min_depth: 0.001 # evaluation (and loss) caps in metres
max_depth: 50.0 # the paper's Table III caps at 50 m; most later work uses 80
crop: [0.40810811, 0.99189189, 0.03594771, 0.96405229] # Garg crop; Eigen: [0.3324324, 0.91351351, 0.0359477, 0.96405229]
crop_fractional: true # the crop is in fractions of the ground truth's H and W (native sizes vary per date)
batch_size: 12 # the paper's batch size
eval_batch_size: 12
num_workers: 4 # loader processes
hflip: true # random horizontal flip in training (updates K)
labelled_fraction: 1.0 # of the training split, the part whose depth trains (its first frames); the rest is unlabelled
unlabelled: null # extra frames without depth: a folder of images, a video file or a ROS bag (T's tensor stage and kd read them)
unlabelled_topic: null # a bag given as unlabelled: its colour topic (null: the bag's one colour topic)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
skip_corrupt: false # true: skip (and count in the log) missing or corrupt training samples instead of failing
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
