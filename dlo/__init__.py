"""dlo: perception, planning and a simulated cell for robotic assembly of cables."""

__version__ = "0.1.0"
