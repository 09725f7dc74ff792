# cream ATE: `python ate.py est=PATH ref=PATH [alignment=se3|sim3] [...]` prints the ATE as JSON.
# For trajectories made elsewhere, e.g. ORB-SLAM2's CameraTrajectory.txt against groundtruth.txt.
defaults:
  - paths: default
  - hydra: default
  - _self_

task_name: ate # top folder under logs/ (only Hydra's own log lands there)
est: ??? # the estimated trajectory file
ref: ??? # the ground-truth trajectory file
est_format: auto # auto (8 fields per line: tum, 12: kitti), tum or kitti
ref_format: auto
times: null # KITTI times.txt for KITTI-format files; null: frame indices are the timestamps
alignment: se3 # se3 (metric: rotation + translation) or sim3 (monocular: plus scale)
max_dt: 0.02 # seconds: timestamp association tolerance (frame indices for KITTI without times)

hydra:
  output_subdir: null # nothing to keep from a scoring run
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
