"""The command-line tools: archsim's CLI, run, docs, the raster benchmark and the calibration."""
