# @package _global_
# The paper's ablation (Table II) on the embedded synthetic world, sized for a 2-core CPU:
#   python train.py -m experiment=ablation seed=0,1,2
# trains the teacher, then R, T, TR and T+TR, for each seed (all teachers first: Hydra's basic launcher runs
# the regime sweep below as the outer loop). Each student reads the teacher of its own seed and sweep.
experiment_name: ablation
optim:
  lr_step_epochs: 2 # Table II's recipe (the synthetic world's main job halves every epoch)
teacher:
  # keyed by sweep and seed: seeds, parallel sweeps and SLURM students never share or pick up a stale teacher
  checkpoint: ${paths.teacher_dir}/${dataset.name}/${experiment_name}/${cream_sweep:}/${teacher.name}-seed${seed}.pt
hydra:
  sweeper:
    params:
      regime: teacher,r,t,tr,t_tr # a regime=... on the command line replaces this list
