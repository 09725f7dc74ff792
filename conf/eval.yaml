# cream evaluation: `python eval.py ckpt=PATH [dataset=NAME] [dataset.KEY=VALUE ...] [key=value ...]`
# Dataset rule: without `dataset=`, the checkpoint's own dataset settings are used and only the dataset.* keys
# given on the command line change them; with `dataset=NAME`, conf/dataset/NAME.yaml (plus those keys) is used.
defaults:
  - paths: default
  - hydra: default
  - dataset: synthetic # composed so dataset.* overrides are checked; see the dataset rule above
  - _self_ # last, so the output folder below replaces the training one

task_name: eval # top folder under logs/
ckpt: ??? # a train.py checkpoint: <run>/checkpoints/best-*.ckpt or last.ckpt; latest = best checkpoint of the newest run in logs/train
split: test # the split to score: test (the paper's tables) or val
batch_size: null # images per forward pass; null: the dataset's eval_batch_size
device: auto # auto: cuda if available, else cpu; or cpu, cuda, cuda:1 (one this machine has)
precision: auto # auto: bf16 body + fp32 solver where the CPU/GPU has bf16 (metrics within 1e-3 of fp32), else fp32
backend: torch # torch: the module (device, precision); or a bench.py backend (ort_fp32, openvino_int8, ...): the exported network there, at batch 1
channels_last: true # NHWC memory layout: faster convolutions on CPU (oneDNN) and GPU tensor cores
median_scaling: false # true: each prediction scaled by median(gt)/median(pred) first (monodepth2's protocol for relative-depth models), stated in the protocol
flip_tta: false # flip test-time augmentation: average the prediction with the un-mirrored one of the mirror
metrics_averaging: null # image (per image, then mean) or pixel (pooled); null: the checkpoint's own setting
save_predictions: false # also write predictions.npz (pred (N,H,W) metres at network resolution, index (N,))
figure:
  indices: [0, 1, 2, 3] # split positions (0 .. the split's size - 1) shown in qualitative.png (RGB | GT | prediction | error); [] for none
diagnostics: # Fig. 6 tensor diagnostics (diagnostics.json, diagnostics.png); off while teacher is null
  teacher: null # auto (the teacher this student learnt from), a teacher .pt file, or a train.py checkpoint
  images: 64 # statistics over the first N >= 1 images of the split; null: all
  indices: ${figure.indices} # split positions shown as rows of diagnostics.png
wandb:
  enabled: false # also log metrics, figures and diagnostics to Weights & Biases
  offline: true # no account, no network: the run lands in the output folder; `wandb sync` uploads it
  init_timeout: 30 # online: seconds to wait for the W&B server, then the run logs offline with one warning
  project: cream # W&B project
  group: null # W&B group, e.g. the experiment name of the training runs

hydra:
  run: # as conf/hydra/default.yaml, named by the checkpoint's regime and the evaluated dataset
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${cream_eval_label:${ckpt},${hydra:overrides.task},${paths.log_dir}}
