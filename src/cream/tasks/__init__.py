"""One task per command (train, evaluate, report, export, bench, check_data, predict, prune, slam and ate),
each called by cream.__main__.launch; resume.py is the training runs' record and claim, shared by train."""
