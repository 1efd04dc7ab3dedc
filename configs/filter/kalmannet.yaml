# Learned Kalman gain (KalmanNet-style GRU over the state + the four difference features of eq. 5).
name: kalmannet
online: true
init_diag: 0.5      # initial diag(K) (appendix A)
