# @package _global_
# Transfer where it pays (docs/training.md, "Few labels"): a teacher trained once on a large labelled pool of scenes (the
# stand-in for a pretrained network) and students on other scenes, of which only 5 % are labelled:
#   python train.py -m experiment=few_labels seed=0,1,2,3,4
#   python report.py runs=logs/train/multirun/<date>/<time>
# The first student that needs the teacher trains it (teacher.pool) and every other student and seed reads it.
# Compute-matched: every student takes 4 epochs x steps_per_epoch steps of dataset.batch_size frames, whatever
# the frames its stages read (the labelled ones, or all). The world: conf/experiment_dataset/few_labels_synthetic.yaml.
experiment_name: few_labels
steps_per_epoch: 60
teacher:
  # one teacher for every seed and sweep, keyed by the world and resolution it was trained for
  checkpoint: ${paths.teacher_dir}/${dataset.name}/few_labels/${teacher.name}-pool-w${oc.select:dataset.seed,0}-${dataset.height}x${dataset.width}.pt
  cache: true # its depth and tensors on the students' frames are computed once for every seed
  wait_min: 120 # a student that finds another process training the teacher waits for it
  pool: # the teacher's own training: the dataset with these keys merged in, at this seed, one pass an epoch
    dataset: {train_split: pool, labelled_fraction: 1.0}
    epochs: 4
    seed: 0
    steps_per_epoch: null
hydra:
  sweeper:
    params:
      regime: r,r_all,kd,t,tr,t_tr,video,video_given,video_kd # a regime=... on the command line replaces this list
