"""Self-supervision from video (monodepth2's recipe): view-synthesis geometry, the photometric loss with
auto-masking and edge-aware smoothness, a small pose network (never exported with a student), and the
camera-to-world pose conventions of the datasets that carry poses."""
