# cream prune: `python prune.py ckpt=PATH backend=NAME resolution=[H,W] target_fps=N` -> a student that fits
# the latency budget (NetAdapt-style channel pruning: Table I's 9 inner and 2 decoder trunk widths, or
# FastDepth's 15 widths)
defaults:
  - paths: default
  - hydra: default # the writable-folder check (cream.cli.CheckWritable); the run folder is set below
  - _self_

task_name: prune # top folder under logs/
ckpt: latest # a train.py checkpoint (or a pruned.ckpt); latest = best checkpoint of the newest run in logs/train
backend: openvino_int8_stream # any bench.py backend: each step's network is timed on it at batch 1
latency_table: null # a latency table file (the export bundle's latency_table.py on a Jetson, or a
  # prune.py run's latency_table.csv) instead of timing on `backend`; fps are then the table's predictions
resolution: [240, 320] # [H, W] the latency is measured at (accuracy stays at the checkpoint's dataset size)
target_fps: null # the budget: frames per second at batch 1 ...
target_ms: null # ... or milliseconds per frame (exactly one of the two)
threads: 0 # as bench.py: 0 = each library's default (all cores)
warmup: 10 # untimed runs before each timing
runs: 50 # timed runs per network and per table entry (bench.py's 50)
calib_images: 16 # training images calibrating the int8 backends (speed only: accuracy is scored in fp32)
prune:
  loss: depth # fine-tune loss: depth (the checkpoint's depth loss) or tensor (against the checkpoint's teacher)
  granularity: 8 # channels: widths stay multiples of this (vector-friendly), down to this minimum
  step_fraction: 0.08 # latency each step removes, as a fraction of the unpruned network's
  proposal_steps: 10 # fine-tune steps of every block's proposal before it is scored
  finetune_steps: 50 # fine-tune steps of the chosen network after each step
  final_steps: 300 # fine-tune steps of the last network (NetAdapt's long-term fine-tune)
  lr: 1.0e-4 # Adam learning rate of every fine-tune
  precision: auto # of the fine-tunes, as trainer.precision: auto = bf16-mixed where the CPU has native bf16, else 32-true
  val_images: 16 # validation frames scoring each proposal (null: all); each step is scored on all of them
  max_steps: 20 # stop (and say so) after this many steps
  table_points: 7 # widths of each shape timed for the latency table (the fit through them gives every width)
  repeats: 3 # timings per network (the median counts); table entries: paired with the starting network's
  seed: 0

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
  job:
    chdir: false
