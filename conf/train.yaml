# cream training: `python train.py [group=option ...] [key=value ...]`
defaults:
  - _self_ # first, so experiment and debug overlays override the keys below
  - paths: default
  - hydra: default
  - optim: adam # the paper's recipe
  - dataset: synthetic
  - optional optim_dataset@optim: ${dataset} # a dataset's own recipe over it, e.g. optim_dataset/synthetic.yaml
  - model: student
  - teacher: small
  - loss: l2
  - regime: r # after loss, so a regime may override the loss
  - trainer: cpu
  - logger: wandb
  - callbacks: default
  - hardware: tx2 # the deployment target of the export callback (conf/hardware/)
  - experiment: null
  - optional experiment_dataset@dataset: ${experiment}_${dataset} # an experiment's own frames, e.g. ablation_synthetic
  - optional regime_schedule: ${experiment}_${regime} # per-regime settings of an experiment, e.g. ablation_paper_t (after the experiment's frames: it may change them)
  - debug: null
  - optional debug_dataset@dataset: ${debug}_${dataset} # e.g. debug=fast shrinks the synthetic world

task_name: train # top folder under logs/
experiment_name: default # W&B group: runs of one experiment compare side by side
seed: 42 # seed_everything for python, numpy, torch and the loader workers
channels_last: true # NHWC memory layout: faster convolutions on CPU (AMX) and GPU tensor cores
solver_bias_init: median # median: the solver's bias starts at the median training depth; zero: at 0 m
resume: null # null: a fresh run; auto: continue the latest unfinished run of this experiment; or a .ckpt path
checkpoint_every_n_steps: 50 # last.ckpt is also written on this step interval (mid-epoch fault tolerance)
test_after_fit: true # score the best checkpoint on the test split at the end
metrics_averaging: image # image: per image then mean (BTS, monodepth2); pixel: pooled over the test set
steps_per_epoch: null # optimiser steps per epoch; null: one pass over the frames the stage reads. Fixed, every regime takes the same steps (experiment=few_labels)
