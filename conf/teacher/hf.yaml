# A pretrained transformers depth model as the teacher (pip install -e '.[hf]'): Depth Anything V2, DPT, GLPN,
# ... saved with save_pretrained; read offline (local_files_only, safetensors). Its CReaM head is fitted first.
arch: hf
name: hf # names the head file
path: ??? # the save_pretrained folder of an AutoModelForDepthEstimation model, e.g. /models/depth-anything-v2-small
features: null # module path of the tensor the head reads; null: the architecture's own (neck fusion / decoder output)
input_size: null # [H, W] the teacher runs at, multiples of its patch size (14 for DINOv2); null: the student's, rounded up
precision: auto # auto: bf16 where the device has it (AVX512-BF16/AMX, Ampere+), else fp32
head_epochs: 3 # epochs of the head fit a student runs when it finds no head file (regime=teacher_head: regime.epochs)
checkpoint: ${paths.teacher_dir}/${dataset.name}/${experiment_name}/hf-${cream_key:${.path}}-${dataset.height}x${dataset.width}-seed${seed}.pt # the fitted head, keyed by source folder, resolution and seed
cache: false # true: the teacher's 64-channel tensors of the training split computed once, on disk (logs/teachers/cache), for every student's tensor stage
wait_min: 0 # minutes a student waits for the head file to appear (SLURM sweeps); 0: fit it, or stop
