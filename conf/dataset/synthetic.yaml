# The embedded synthetic RGB-D world: ray-cast rooms with metric depth and camera poses, made on first use.
# Its training recipe (Adam 1e-3) is conf/optim_dataset/synthetic.yaml; real datasets keep the paper's 1e-4.
defaults:
  - /schema/dataset@_here_: synthetic # types: cream.settings.dataset_schemas
  - _self_
name: synthetic
root: ${paths.data_dir}/synthetic # cache folder; one sub-folder per world spec
seed: 0 # world seed: rooms, objects, textures, trajectories
height: 72 # training and evaluation resolution (divisible by 8): the main job's, sized for 5 minutes on
width: 96 # a 2-core AVX2 CPU; experiment=ablation trains 160x120 (conf/experiment_dataset/)
hfov_deg: 60.0 # horizontal field of view of the pinhole camera
frames_per_scene: 12 # frames along each room's camera trajectory
fps: 2.0 # trajectory frame rate: frames 0.5 s apart give varied views (SLAM sequences use 30)
scenes: # rooms per split; the splits use disjoint rooms
  train: 100
  val: 10
  test: 10
rgb_noise: 0.01 # sensor noise, std in [0, 1] RGB units
depth_noise: 0.0 # relative depth noise on the ground truth
limit: {train: null, val: null, test: null} # frames per split (>= 1; null: all), e.g. 'dataset.limit={train: 24}'
min_depth: 0.001 # caps in metres for loss and metrics
max_depth: 10.0
crop: null # no evaluation crop: every pixel is rendered
crop_fractional: false
batch_size: 6 # the main job's (300 steps an epoch); the paper's 12 in experiment=ablation
eval_batch_size: 24
num_workers: 0 # the arrays live in memory; workers only add start-up time here
hflip: true # random horizontal flip (updates the intrinsics)
labelled_fraction: 1.0 # of the training split, the part whose depth trains (its first scenes); the rest is unlabelled
unlabelled: null # extra frames without depth: a folder of images, a video file or a ROS bag (T's tensor stage and kd read them)
unlabelled_topic: null # a bag given as unlabelled: its colour topic (null: the bag's one colour topic)
unlabelled_step: 1 # keep every n-th unlabelled frame (a long video)
unlabelled_intrinsics: null # [fx, fy, cx, cy] of the unlabelled frames in the file's pixels: regime=video reads them as a sequence
max_image_pixels: 50000000 # an image or video frame of more pixels is refused before decoding (null: no cap)
train_split: train # the split training reads: train, or another key of scenes (experiment=few_labels: the teacher's pool)
