# Offline (whole-sequence) Gaussian smoothing of the observation (scipy.ndimage.gaussian_filter1d).
name: gaussian
online: false
sigma: 2.0
