# NYU Depth v2 as it ships: the labelled .mat (HDF5, read lazily) + splits.mat, or the "sync" PNG lists.
defaults:
  - /schema/dataset@_here_: nyu # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: nyu
root: ${paths.data_dir}/nyu # folder holding the files below
layout: labelled # labelled: nyu_depth_v2_labeled.mat + splits.mat (795/654); sync: the list files of `lists`
labelled_file: nyu_depth_v2_labeled.mat # labelled layout, relative to root
splits_file: splits.mat # the official MATLAB v5 split (trainNdxs/testNdxs, 1-based)
gt: depths # labelled ground truth: depths (filled) or rawDepths (raw Kinect, holes invalid)
lists: # sync layout: '<rgb> <depth> <focal>' lines, paths relative to root (a leading / too)
  train: nyudepthv2_train_files_with_gt.txt
  test: nyudepthv2_test_files_with_gt.txt
depth_scale: 1000.0 # sync layout: PNG value / depth_scale = metres (millimetres)
val_scenes: 0.1 # fraction of the training scenes held out, whole (no room in both), as the val split that picks best-*.ckpt
val_count: 0 # N > 0: the last N training frames are the val split instead; val_scenes=0 val_count=0: val is the test split (selection on test: stated in metrics.json)
intrinsics: null # [fx, fy, cx, cy] at 640x480; null: 518.86, 519.47, 325.58, 253.74 (sync: the list's focal)
height: 240 # network input, the paper's 320x240 (divisible by 8)
width: 320
min_depth: 0.001 # evaluation (and loss) caps in metres
max_depth: 10.0
crop: [45, 471, 41, 601] # Eigen crop (top, bottom, left, right) in pixels of the 480x640 ground truth; other: [20, 460, 24, 616]
crop_fractional: false # the crop is in pixels
batch_size: 12 # the paper's batch size
eval_batch_size: 12
num_workers: 4 # loader processes (each opens its own handle on the .mat)
hflip: true # random horizontal flip in training (updates K)
labelled_fraction: 1.0 # of the training split, the part whose depth trains (its first frames); the rest is unlabelled
unlabelled: null # extra frames without depth: a folder of images, a video file or a ROS bag (T's tensor stage and kd read them)
unlabelled_topic: null # a bag given as unlabelled: its colour topic (null: the bag's one colour topic)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
skip_corrupt: false # true: skip (and count in the log) missing or corrupt training samples instead of failing
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
