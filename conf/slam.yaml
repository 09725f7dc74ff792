# cream SLAM: `python slam.py ckpt=PATH [sequence.source=synthetic|tum|kitti_odometry|bag] [slam.backend=...] [KEY=VALUE ...]`
# Predicts depth for every frame, writes an ORB-SLAM2/3 RGB-D sequence, runs SLAM (ORB-SLAM3, or the built-in
# odometry) RGB-D on predicted and ground-truth depth and monocular, scores them (ATE, Table IV) and plots
# Figs. 9 and 10.
defaults:
  - paths: default
  - hydra: default
  - dataset: synthetic # the built vocabulary's training images when ckpt=null (otherwise the checkpoint's own dataset)
  - /schema@slam: slam # types of the slam node (cream.settings.slam_keys.SlamConfig)
  - _self_ # last, so the output folder below replaces the training one

task_name: slam # top folder under logs/
ckpt: null # a train.py checkpoint (best-*.ckpt); latest = the best of the newest run in logs/train; null: an untrained Student, for smoke tests only
sequence:
  source: synthetic # synthetic (built-in world), tum (a TUM RGB-D folder), kitti_odometry or bag (a ROS bag)
  root: ${paths.data_dir}/tum # tum: the folder holding sequence folders; kitti_odometry: the folder with sequences/ and poses/; bag: the folder holding the bag
  name: null # tum: the sequence folder (e.g. rgbd_dataset_freiburg1_xyz); kitti_odometry: e.g. "00"; bag: file.bag, a ROS 2 bag folder or file.mcap (an absolute path too)
  intrinsics: null # [fx, fy, cx, cy] of the stored frames; null: tum from the freiburg name, kitti from calib.txt, bag from its CameraInfo
  topics: {colour: null, depth: null, camera_info: null} # bag: the topics, as dataset=bag's (null: found by message type)
  pose_topic: null # bag: the ground-truth trajectory's nav_msgs/Odometry or tf topic, as dataset=bag's (null: no ground truth, no ATE)
  pose_frames: null # bag: tf [parent, child] (the world's and the camera's frames); null: an Odometry's own
  pose_frame_convention: optical # bag: the child frame's axes: optical (x right, y down, z forward) or body (REP 103)
  pose_max_gap: 0.1 # bag: seconds between two pose messages still interpolated across
  depth_scale: 5000.0 # tum: stored depth value / depth_scale = metres
  max_dt: 0.02 # tum, bag: rgb/depth pairing tolerance in seconds
  limit: null # use only the first N frames (tum, kitti_odometry, bag)
  seed: 0 # synthetic: world seed
  split: test # synthetic: which split's rooms
  scene: 0 # synthetic: room index within the split
  height: 120 # synthetic: frame size
  width: 160
  frames: 60 # synthetic: frames along the trajectory
  fps: 30.0 # synthetic: frame rate (30 gives SLAM-like small steps)
  gaze: objects # synthetic: objects (turn to keep furniture in view, as an operator would) or sweep (training's)
slam:
  backend: auto # orbslam3 (ORB-SLAM3 via pyorbslam3, the orbslam3 extra), odometry (built-in), auto: orbslam3 where pyorbslam3 imports, else odometry
  vocabulary: null # ORB-SLAM's ORBvoc.txt (the ORB-SLAM3 repository's Vocabulary/ORBvoc.txt.tar.gz, extracted); null: build one from the checkpoint's training images
  vocab_cache: ${paths.data_dir}/orb_vocabulary # built vocabularies, one file per hash of their inputs
  vocab: # the built vocabulary (slam.vocabulary=null): DBoW2 text format, as ORB-SLAM loads it
    k: 10 # branching factor of the tree
    levels: 5 # depth L: at most k^L words (the standard ORBvoc.txt: k=10, L=6)
    images: 300 # training images, spread evenly over the training split, at the sequence's frame size
    features: 1000 # ORB keypoints per training image
    scale_factor: 1.2 # ORB pyramid scale, as ORB-SLAM's extractor
    pyramid: 8 # ORB pyramid levels
    fast: 7 # FAST threshold (ORB-SLAM's minThFAST)
    iterations: 20 # k-majority iterations per node, at most
    seed: 0 # k-means++ seeding
  orb: # ORB-SLAM3's ORBextractor.*; null: scaled to the frame size (640x480 and up: 1000 features, 8 levels, FAST 20/7)
    features: null # nFeatures: keypoints per frame (RGB-D initialisation needs more than 500)
    scale_factor: null # scaleFactor (1.2)
    levels: null # nLevels: pyramid levels (scaled: the smallest level keeps 64 pixels on its shorter side)
    ini_fast: null # iniThFAST (scaled: 20 at 640x480 down to 8)
    min_fast: null # minThFAST, where a grid cell has no corner at iniThFAST (scaled: 7 down to 3)
  timeout_s: 1800 # seconds per ORB-SLAM3 run: a child still running then is stopped and named; null: no limit
odometry: # slam.backend=odometry
  method: rgbd # rgbd (photometric + ICP, cv2.Odometry RGB_DEPTH), rgb (photometric; tolerates weak depth) or icp
  min_depth: 0.1 # metres: nearer depth is ignored by the odometry
  max_depth: null # metres: farther depth is ignored; null: the network's depth cap
  max_depth_diff: 0.07 # metres: ICP pairs whose depths differ more are dropped (OpenCV's default 0.07)
  max_speed: null # m/s: a faster estimated step (over its frame interval) counts as lost track; null: the
    # source's (hand-held synthetic and TUM 3 m/s, KITTI's car 40 m/s)
mono: true # also run monocular SLAM (ORB-SLAM3 monocular, or the essential-matrix baseline), scored with Sim(3) alignment
gt_depth: true # also run RGB-D SLAM on ground-truth depth (the upper bound) where the sequence has it
ate_max_dt: 0.02 # seconds: timestamp association tolerance of the ATE
scale_window: 15 # frames: window of the scale-along-the-trajectory plot (Fig. 10); short windows show jitter

hydra:
  run: # as conf/hydra/default.yaml, named by the sequence source
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${sequence.source}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
