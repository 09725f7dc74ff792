# x86 CPU (bench.py backends: PyTorch, ONNX Runtime, OpenVINO)
defaults:
  - /schema@_here_: hardware # types: cream.export.profiles.HardwareConfig
  - _self_
name: x86_cpu # profile name: folder of the export and label of the timings
kind: cpu # jetson (nvpmodel + jetson_clocks in the bundle), gpu (desktop, nvidia-smi only) or cpu (bench.py only)
description: "x86 CPU (bench.py backends: PyTorch, ONNX Runtime, OpenVINO)" # shown in the bundle's run.sh and in the tables
jetpack: null # JetPack release assumed; the bundle records the real one from /etc/nv_tegra_release and dpkg
l4t: null # L4T release of that JetPack
tensorrt: null # TensorRT whose ONNX parser must read the export (opset range and op set are checked against it)
opset: 17 # ONNX opset of the export (must lie in the TensorRT version's range)
graph: cpu # cream.export.cpu_graph's exact rewrite (faster with OpenVINO); tensorrt: the paper's layers
precisions: [fp32, bf16, int8] # engines to build and time; int8 = Q/DQ model calibrated on training images
dla_cores: 0 # DLA engines on the module; each adds an fp16 DLA run with GPU fallback
nvpmodel_mode: null # nvpmodel -m id to time in; ids differ per module and JetPack: run.sh checks it against
nvpmodel_name: null # the mode's NAME in /etc/nvpmodel.conf, and stops (FORCE=1 overrides) when they differ
resolutions: [[480, 640], [240, 320], [192, 640], [96, 320]] # [H, W] to export and time: Table V's four
warmup_ms: 2000 # trtexec --warmUp in milliseconds before the timed runs
timed_runs: 50 # timed runs per resolution and precision (the paper: 50)
workspace_mib: 0 # trtexec --memPoolSize=workspace:<MiB> for the engine build
