# Jetson TX2 (Pascal, 256 CUDA cores), the paper's embedded board
defaults:
  - /schema@_here_: hardware # types: cream.export.profiles.HardwareConfig
  - _self_
name: tx2 # profile name: folder of the export and label of the timings
kind: jetson # jetson (nvpmodel + jetson_clocks in the bundle), gpu (desktop, nvidia-smi only) or cpu (bench.py only)
description: "Jetson TX2 (Pascal, 256 CUDA cores), the paper's embedded board" # shown in the bundle's run.sh and in the tables
jetpack: '4.6.4' # JetPack release assumed; the bundle records the real one from /etc/nv_tegra_release and dpkg
l4t: '32.7.4' # L4T release of that JetPack
tensorrt: '8.2' # TensorRT whose ONNX parser must read the export (opset range and op set are checked against it)
opset: 13 # ONNX opset of the export (must lie in the TensorRT version's range)
graph: tensorrt # Table I's layers as the paper deployed them (TensorRT)
precisions: [fp32, fp16] # engines to build and time; int8 = Q/DQ model calibrated on training images
dla_cores: 0 # DLA engines on the module; each adds an fp16 DLA run with GPU fallback
nvpmodel_mode: 0 # nvpmodel -m id to time in; ids differ per module and JetPack: run.sh checks it against
nvpmodel_name: MAXN # the mode's NAME in /etc/nvpmodel.conf, and stops (FORCE=1 overrides) when they differ
resolutions: [[480, 640], [240, 320], [192, 640], [96, 320]] # [H, W] to export and time: Table V's four
warmup_ms: 2000 # trtexec --warmUp in milliseconds before the timed runs
timed_runs: 50 # timed runs per resolution and precision (the paper: 50)
workspace_mib: 1024 # trtexec --memPoolSize=workspace:<MiB> for the engine build
