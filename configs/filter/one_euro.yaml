# One-Euro filter (Casiez et al. 2012) on the observation, online: speed-adaptive low-pass per coordinate.
name: one_euro
fps: ${dataset.fps}
min_cutoff: 1.0     # Hz: smoothing of slow motion (lower = smoother)
beta: 0.05          # cutoff growth with speed (higher = less lag on fast motion)
d_cutoff: 1.0       # Hz: low-pass of the speed estimate
