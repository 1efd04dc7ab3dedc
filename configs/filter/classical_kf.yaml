# filterpy KalmanFilter gain schedule with Q = ratio * I, R = I (Table 4), applied inside the physics loop.
name: classical_kf
online: true
ratio: 1.0
innovation: product  # product: the authors' quaternion-product innovation and update | linear: raw 67-vector
