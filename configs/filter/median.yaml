# Offline (whole-sequence) median smoothing of the observation (scipy.signal.medfilt).
name: median
kernel: 5
