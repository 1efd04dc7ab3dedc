"""The OSDCap method: OSDNet, the closed-loop step (paper eq. 3-10) and the frame-by-frame tracker."""
