"""Ocean scenarios: grids, the embedded generator, preprocessing and netCDF I/O (numpy/scipy only)."""
