"""Perception: works on numbers (images, depth, intrinsics, poses), never on the cell backend."""
