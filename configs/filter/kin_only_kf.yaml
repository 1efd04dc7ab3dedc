# filterpy constant-velocity Kalman filter on the observation alone (no physics): cKF_kin_only.
name: kin_only_kf
process_noise: 1.0      # white-acceleration spectral density (per coordinate, per frame)
measurement_noise: 1.0
