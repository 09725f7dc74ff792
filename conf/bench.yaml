# cream bench: `python bench.py [ckpt=PATH|latest|null] [backends=[...]] [key=value ...]` -> Table V on this machine
defaults:
  - paths: default
  - hydra: default # the writable-folder check (cream.cli.CheckWritable); the run folder is set below
  - dataset: synthetic # test split for the accuracy deltas when ckpt=null (otherwise the checkpoint's dataset)
  - hardware: x86_cpu # resolutions to time (hardware.resolutions)
  - _self_

task_name: bench # top folder under logs/
ckpt: latest # a train.py checkpoint; latest = best checkpoint of the newest run in logs/train; null = untrained Student
models: null # peers timed in the same run instead of ckpt alone, e.g. [student,fastdepth,depth_anything_v2_small]
  # or a checkpoint path among them, each once: a peer name is built from its published configuration with random
  # weights (speed only; said in the table); bench.md adds each network's fps ratio to Table I's on the same backend
# at least one, each once; unavailable ones are skipped with a note; openvino_int8_stream: the int8 model as a
# video pipeline, one stream per core and one frame more in flight than streams (throughput; latency about 3 frame
# times on 2 cores);
# openvino_int8_avx2(_stream): the same on the avx2 graph (deconvs as phase convs: all-int8 without AMX)
backends: [torch_fp32, torch_cl_bf16, ort_fp32, openvino_fp32, openvino_bf16, openvino_int8, openvino_int8_stream, openvino_int8_avx2, openvino_int8_avx2_stream, cuda_fp16]
resolutions: null # [[H, W], ...] to time (multiples of 8, at most 4096x4096 pixels); null = hardware.resolutions (Table V's four)
opset: 17 # opset of the ONNX files ONNX Runtime and OpenVINO read
warmup: 10 # untimed runs before the timed ones (>= 0)
runs: 50 # timed batch-1 runs per resolution and backend, >= 1 (the paper: 50)
threads: 0 # >= 0: intra-op threads for torch, ONNX Runtime and OpenVINO (openvino_int8_stream: that many
  # one-thread streams); 0 = each library's default (all cores)
calib_images: 64 # training images for int8 post-training quantization (real images of the dataset, not noise)
accuracy: true # delta1 and rmse change of every backend against torch_fp32 on the test split
accuracy_images: null # cap on test images for the accuracy pass; null = all of them
roofline_size: 2048 # per precision: n^3 matmuls and a 3x3 256-channel conv at (n/16)^2 (cream.runtime.timing)
roofline_repeats: 5 # best of this many runs of each
wandb: false # also log the table to an offline W&B run in the bench folder
out_dir: null # null = this run's folder below logs/bench/runs/

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${hardware.name}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${hardware.name}
  job:
    chdir: false
