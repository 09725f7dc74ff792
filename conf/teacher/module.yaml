# Any PyTorch module as the teacher: teacher.target builds it (a torch.nn.Module subclass, imported like
# `import`), teacher.weights fills it (a state_dict file, weights-only), teacher.features names the layer the
# CReaM head reads (a forward hook). Its head is fitted first, as for teacher=hf.
arch: module
name: module # names the head file
target: ??? # import path of the class, e.g. mynets.depth.MyDepthNet
kwargs: {} # its constructor's keyword arguments
weights: null # a state_dict file (.pt/.pth, loaded weights-only); null: the constructor's initialisation
features: ??? # module path of the (B, C, H, W) tensor the head reads, e.g. decoder.4
mean: [0.485, 0.456, 0.406] # its input normalisation (RGB in [0, 1] -> (x - mean) / std)
std: [0.229, 0.224, 0.225]
input_multiple: 32 # its input size multiple (total stride or patch size)
input_size: null # [H, W] it runs at (multiples of input_multiple); null: the student's, rounded up
precision: auto
head_epochs: 3
checkpoint: ${paths.teacher_dir}/${dataset.name}/${experiment_name}/module-${cream_key:${.target},${.weights}}-${dataset.height}x${dataset.width}-seed${seed}.pt
cache: false # true: the teacher's 64-channel tensors of the training split computed once, on disk (logs/teachers/cache), for every student's tensor stage
wait_min: 0
