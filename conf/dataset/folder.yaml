# Bring your own data: RGB and depth files paired by name (or listed), with scale, intrinsics and caps here.
defaults:
  - /schema/dataset@_here_: folder # types: cream.settings.dataset_schemas
  - augment: default # dataset.augment.*: conf/dataset/augment/ (default, none)
  - _self_
name: folder
root: ${paths.data_dir}/folder # the dataset folder
splits: # per split: a sub-folder with rgb/ and depth/ (paired by file name), or a '<rgb> <depth>' list file
  train: train
  val: val
  test: test
rgb_dir: rgb # image sub-folder name (png, jpg)
depth_dir: depth # depth sub-folder name (16-bit png, tif, npy); same file name (stem) as the image
depth_scale: 1000.0 # stored value / depth_scale = metres (1000: millimetre PNGs; 1: float metres)
invalid_value: 0.0 # stored value meaning "no depth" (null: only NaN/inf are invalid)
intrinsics: null # [fx, fy, cx, cy] at the files' resolution; null: batches carry no K
height: 240 # network input (divisible by 8)
width: 320
min_depth: 0.001 # evaluation (and loss) caps in metres
max_depth: 10.0
crop: null # evaluation crop (top, bottom, left, right) or null
crop_fractional: false # true: the crop is in fractions of H and W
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
