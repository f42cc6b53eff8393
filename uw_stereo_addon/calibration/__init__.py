"""Calibration of a stereo rig from images of a target.

- ``observations``: detection of the target in a stereo image set, as per-camera and stereo views;
- ``air``: in-air calibration of both pinholes and of R, T with OpenCV (Zhang's method);
- ``refractive``: the housings underwater, by bundle adjustment of the exact projection;
- ``baselines``, ``report``: the calibrations users compare against, and the calibration report.
"""
