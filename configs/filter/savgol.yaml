# Offline Savitzky-Golay smoothing of the observation (scipy.signal.savgol_filter).
name: savgol
online: false
window: 9     # frames, odd
order: 2      # polynomial degree (< window)
