"""The simulated cell (pybullet, DIRECT mode). Only the cell backend imports pybullet."""
