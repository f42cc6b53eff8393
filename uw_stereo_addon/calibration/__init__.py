"""Calibration of a stereo rig from images of a target.

- ``observations``: detection of the target in a stereo image set, as per-camera and stereo views;
- ``air``: in-air calibration of both pinholes and of R, T with OpenCV (Zhang 2000);
- ``refractive``: the housings underwater, by bundle adjustment of the exact projection, and
  ``least_squares``, its robust Levenberg-Marquardt solver and the parameter covariance;
- ``pipeline``: every step on an in-air and an underwater image set (what the CLI and the job run);
- ``selfcal``: baseline (c), self-calibration with a known baseline;
- ``baselines``, ``report``: the calibrations users compare against, and the calibration report.
"""
