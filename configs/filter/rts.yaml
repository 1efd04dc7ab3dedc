# Offline Rauch-Tung-Striebel smoother (filterpy) over the constant-velocity KF of kin_only_kf.
name: rts
process_noise: 1.0      # white-acceleration spectral density (per coordinate, per frame), as kin_only_kf
measurement_noise: 1.0
