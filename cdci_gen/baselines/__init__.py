"""Baselines the confidence interval observer is compared with (paper section 5).

``ekf``: an extended Kalman filter (filterpy) on the same interval log;
``guaranteed``: the guaranteed interval observer, intersections only.
"""
