# Feet in the ground-truth fit of the real datasets (osdbench/data/ik.py, FeetTerms); shared by h36m,
# fit3d and sportspose. Weights multiply squared metres, like the keypoint error of the fit.
enabled: true
floor: 100.0          # no foot point (ankle, foot, toe) below the floor (z = 0), every frame
stance: 10.0          # a planted foot's foot and toe points at the sole height (the lowest point on the floor, flat)
slide: 10.0           # a planted foot's foot and toe points do not move horizontally
sole: 10.0            # where the dataset measures foot points (Fit3D): the lowest one's height, every frame
stance_height: 0.04   # m: planted when the ankle (or measured foot point) is this close to its 5th-percentile height
stance_speed: 0.4     # m/s: ... and the ankle moves slower than this
accept_stance_mm: 15.0  # labels come from the fitted feet when their lowest point during stance is within this
accept_below_mm: 10.0   # ... and no foot point goes deeper below the floor; else from the measured stance
