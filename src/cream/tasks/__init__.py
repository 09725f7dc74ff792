"""One task per command (train, evaluate, report, export, bench, check_data, predict, prune, slam and ate),
each called by cream.__main__.launch; resume.py is the training runs' record and claim, shared by train."""

__all__ = [
    # the modules other packages may import (cream.tasks.<module>); any other module is the package's own
    "bench",
    "check_data",
    "evaluate",
    "export",
    "predict",
    "prune",
    "report",
    "slam",
    "train",
]
