# cream export: `python export.py [ckpt=PATH|latest|null] [hardware=tx2|xavier_nx|...] [key=value ...]`
defaults:
  - paths: default
  - hydra: default # the writable-folder check (cream.cli.CheckWritable); the run folder is set below
  - dataset: synthetic # calibration images when ckpt=null (otherwise the checkpoint's own dataset)
  - hardware: tx2 # the deployment target: TensorRT version, opset, precisions, resolutions, power mode
  - _self_

task_name: export # top folder under logs/
ckpt: latest # a train.py checkpoint; latest = best checkpoint of the newest run in logs/train; null = untrained Student (timing only)
resolutions: null # [[H, W], ...] to export; null = the profile's hardware.resolutions
opset: null # null = the profile's hardware.opset (checked against its TensorRT version)
dynamo: false # false: legacy TorchScript exporter (any opset, no onnxscript); true: torch.export based (needs onnxscript)
parity_tol: 1.0e-4 # max |ONNX Runtime - PyTorch|, metres per metre of the largest |depth| (>= 1 m), fp32; null: skip
calib_images: 64 # training images in the int8 calibration batch (profiles with int8; 0 = none)
bundle: true # write the trtexec timing bundle (run.sh, parse_trtexec.py) for jetson and gpu profiles
latency_table: false # also blocks/*.onnx and run_blocks.sh in the bundle: on the device it times every block
  # shape prune.py may ask for and writes latency_table_<W>x<H>.csv (python prune.py latency_table=<file>)
latency_granularity: 8 # channel steps of the block files (prune.granularity of the search that reads them)
out_dir: null # null = this run's folder below logs/export/runs/

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${hardware.name}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${hardware.name}
  job:
    chdir: false
