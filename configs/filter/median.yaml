# Offline (whole-sequence) median smoothing of the observation (scipy.signal.medfilt).
name: median
online: false
kernel: 5
