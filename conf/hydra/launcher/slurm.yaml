# SLURM through hydra-submitit-launcher (`pip install -e '.[slurm]'`): every run of a multirun is one job.
# SLURM starts one task per device and Lightning reads the ranks from SLURM's environment, so nothing is
# relaunched inside the job: use it with trainer=ddp (trainer.devices GPUs on trainer.num_nodes nodes).
defaults:
  - submitit_slurm

partition: null # your cluster's partition (null: the cluster default)
account: null # accounting project, where the cluster needs one
qos: null
timeout_min: 720 # wall-clock limit of each job
nodes: ${oc.select:trainer.num_nodes,1} # one SLURM node per Lightning node
tasks_per_node: ${oc.select:trainer.devices,1} # one task (rank) per GPU: SLURM starts the ranks, not Lightning
gpus_per_node: ${oc.select:trainer.devices,1}
cpus_per_task: 8 # data-loading workers per rank + 1
mem_gb: 64 # per node
name: cream-${regime.name}-${dataset.name}
submitit_folder: ${hydra.sweep.dir}/.submitit/%j # job scripts and SLURM logs
setup: [] # shell lines run before the job, e.g. ["module load cuda"]; non-empty only with allow_launcher_shell=true typed on the command line
additional_parameters: {} # any other sbatch option, e.g. {constraint: a100}; non-empty needs allow_launcher_shell=true too
