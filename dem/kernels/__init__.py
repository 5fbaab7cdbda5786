"""Numba kernels of the DEM engine.

OpenMP (numba's default threading layer here) spins 300,000 times after each parallel region
before its threads sleep. On a machine shared with other busy processes that spinning steals
the core the working thread needs: a 5000-sphere step took 37 ms instead of 1.5 ms (2 threads,
load 9 on 2 cores). A short spin still catches the back-to-back regions of a step. Set before
libgomp loads (numba loads it at the first parallel call); a value the user set is kept.
"""

import os

os.environ.setdefault("GOMP_SPINCOUNT", "1000")
