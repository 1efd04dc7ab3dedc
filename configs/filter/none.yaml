# No filtering: the observation as it is (with dynamics, PD tracks the raw observation).
name: none
