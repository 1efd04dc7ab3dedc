# Offline Savitzky-Golay smoothing of the observation (scipy.signal.savgol_filter).
name: savgol
window: 9     # frames, odd
order: 2      # polynomial degree (< window)
