root_dir: ${oc.env:CREAM_ROOT,.} # the checkout; train.py sets CREAM_ROOT to its own folder
log_dir: ${paths.root_dir}/logs # every run writes below here
data_dir: ${paths.root_dir}/data # dataset caches (the synthetic world) and, by default, dataset roots
teacher_dir: ${paths.log_dir}/teachers # where teacher runs publish their weights for the students
output_dir: ${hydra:runtime.output_dir} # this run's folder
