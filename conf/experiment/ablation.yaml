# @package _global_
# The paper's ablation (Table II): `python train.py -m experiment=ablation regime=teacher,r,t,tr,t_tr`
experiment_name: ablation
