"""Figures: colour maps and depth panels (colour), the evaluation's Figs. 6-8 (eval_panels), and SLAM's
Figs. 9-10 (trajectories, which needs matplotlib from the slam extra, so nothing here imports it eagerly)."""
