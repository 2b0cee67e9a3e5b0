"""Control logic that runs the same on the simulated and the real cell: it acts through the cell's
interface (dlo/sim/cell.py, dlo/real/cell.py) and reads only what a real robot could."""
