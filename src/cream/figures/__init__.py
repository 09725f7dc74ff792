"""Figures: colour maps and depth panels (colour), the evaluation's Figs. 6-8 (eval_panels), and SLAM's
Figs. 9-10 (trajectories) and prune.py's Pareto curve (pareto), with matplotlib; nothing here imports it
eagerly."""

__all__ = [
    # the modules other packages may import (cream.figures.<module>); any other module is the package's own
    "eval_panels",
    "pareto",
    "trajectories",
]
