# cream SLAM: `python slam.py ckpt=PATH [sequence.source=synthetic|tum|kitti_odometry] [sequence.KEY=VALUE ...]`
# Predicts depth for every frame, writes an ORB-SLAM2 RGB-D sequence, runs RGB-D odometry on predicted and
# ground-truth depth and a monocular baseline, scores them (ATE, Table IV) and plots Figs. 9 and 10.
defaults:
  - paths: default
  - hydra: default
  - _self_ # last, so the output folder below replaces the training one

task_name: slam # top folder under logs/
ckpt: null # a train.py checkpoint (best-*.ckpt); latest = the best of the newest run in logs/train; null: an untrained Student, for smoke tests only
sequence:
  source: synthetic # synthetic (built-in world), tum (a TUM RGB-D folder) or kitti_odometry
  root: ${paths.data_dir}/tum # tum: the folder holding sequence folders; kitti_odometry: the folder with sequences/ and poses/
  name: null # tum: the sequence folder (e.g. rgbd_dataset_freiburg1_xyz); kitti_odometry: e.g. "00"
  intrinsics: null # [fx, fy, cx, cy] of the stored frames; null: tum from the freiburg name, kitti from calib.txt
  depth_scale: 5000.0 # tum: stored depth value / depth_scale = metres
  max_dt: 0.02 # tum: rgb/depth pairing tolerance in seconds
  limit: null # use only the first N frames (tum, kitti_odometry)
  seed: 0 # synthetic: world seed
  split: test # synthetic: which split's rooms
  scene: 0 # synthetic: room index within the split
  height: 120 # synthetic: frame size
  width: 160
  frames: 60 # synthetic: frames along the trajectory
  fps: 30.0 # synthetic: frame rate (30 gives SLAM-like small steps)
  gaze: objects # synthetic: objects (turn to keep furniture in view, as an operator would) or sweep (training's)
odometry:
  method: rgbd # rgbd (photometric + ICP, cv2.Odometry RGB_DEPTH), rgb (photometric; tolerates weak depth) or icp
  min_depth: 0.1 # metres: nearer depth is ignored by the odometry
  max_depth: null # metres: farther depth is ignored; null: the network's depth cap
  max_depth_diff: 0.07 # metres: ICP pairs whose depths differ more are dropped (OpenCV's default 0.07)
  max_speed: null # m/s: a faster estimated step (over its frame interval) counts as lost track; null: the
    # source's (hand-held synthetic and TUM 3 m/s, KITTI's car 40 m/s)
mono: true # also run the monocular (essential-matrix) baseline, scored with Sim(3) alignment
gt_depth: true # also run the odometry on ground-truth depth (the upper bound) where the sequence has it
ate_max_dt: 0.02 # seconds: timestamp association tolerance of the ATE
scale_window: 15 # frames: window of the scale-along-the-trajectory plot (Fig. 10); short windows show jitter

hydra:
  run: # as conf/hydra/default.yaml, named by the sequence source
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${sequence.source}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
