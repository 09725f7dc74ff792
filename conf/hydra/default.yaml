run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}_${regime.name}_${dataset.name}
sweep:
  dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
  subdir: ${hydra.job.num}_${regime.name}_seed${seed}
job:
  chdir: false # keep the working directory; paths are absolute
job_logging:
  root:
    level: INFO
callbacks:
  launcher: # a multirun: one line if SLURM's launcher is chosen where SLURM is not, or a value is refused
    _target_: cream.cli.CheckLauncher
  writable: # stop with one line if the run folder cannot be written
    _target_: cream.cli.CheckWritable
