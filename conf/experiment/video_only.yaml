# @package _global_
# Learning from video with no depth label at all (docs/training.md, "Learning from video"): the few-labels world
# (conf/experiment_dataset/video_only_synthetic.yaml: the same 100 training scenes), where R keeps its 5 % of
# labelled frames and the video regimes keep none (conf/regime_schedule/video_only_*.yaml):
#   python train.py -m experiment=video_only seed=0,1,2,3,4
#   python report.py runs=logs/train/multirun/<date>/<time>
# Compared median-scaled per image (report.md's second table), as the self-supervised literature reports: the
# pose network's depth has no metric scale; video_given's comes from the world's poses, video_kd's from the
# teacher. The same teacher file as experiment=few_labels (one world, one teacher); compute-matched: 4 epochs
# x steps_per_epoch steps of dataset.batch_size frames for every student.
experiment_name: video_only
steps_per_epoch: 60
teacher:
  checkpoint: ${paths.teacher_dir}/${dataset.name}/few_labels/${teacher.name}-pool-w${oc.select:dataset.seed,0}-${dataset.height}x${dataset.width}.pt
  cache: true
  wait_min: 120
  pool:
    dataset: {train_split: pool, labelled_fraction: 1.0}
    epochs: 4
    seed: 0
    steps_per_epoch: null
hydra:
  sweeper:
    params:
      regime: r,video,video_given,video_kd # a regime=... on the command line replaces this list
