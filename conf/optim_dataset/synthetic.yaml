# @package optim
# The synthetic world's recipe over the chosen optim group (train.py: `optional optim_dataset@optim:
# ${dataset}`): the minutes-long CPU default starts 10x higher than the paper's Adam 1e-4 and halves faster.
# Keys on the command line still win: optim.lr=1e-4 trains the synthetic world with the paper's recipe.
lr: 1.0e-3
lr_step_epochs: 1 # halved every epoch: the main job's 3 epochs end at 2.5e-4 (experiment=ablation: every 2)
