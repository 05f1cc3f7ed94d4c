"""The house: configs, traces, fixed-point formats, work records and stats, the JIT, errors and results on disk."""
