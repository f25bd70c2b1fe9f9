"""Perception: the jittable raycaster over floor plans (``render``: RGB, depth and a semantic channel at any pose)
and the view features built from what a view sees (``features``: ResNet-like vectors per panorama view)."""
