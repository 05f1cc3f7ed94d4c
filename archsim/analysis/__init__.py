"""What users run archsim for, beyond one run: ground truth and error metrics (reference.py,
metrics.py), sweeps over configs and technique options that resume and scale out (sweep.py), and
reports that plot speed against samples, error and architecture (report.py). Nothing here models the
VGX; it drives the machine and reads its results."""
