"""The math the method is written in: the state layout, the proxy skeleton, network inputs, losses, metrics.

Pure functions and constants; imports nothing from osdbench but itself.
"""
