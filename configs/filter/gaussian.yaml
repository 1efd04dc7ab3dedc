# Offline (whole-sequence) Gaussian smoothing of the observation (scipy.ndimage.gaussian_filter1d).
name: gaussian
sigma: 2.0
