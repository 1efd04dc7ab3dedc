# filterpy KalmanFilter gain schedule with Q = ratio * I, R = I (Table 4), applied inside the physics loop.
name: classical_kf
ratio: 1.0
