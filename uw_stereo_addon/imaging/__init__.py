"""Layer 2, images and what is in them: stereo image sets and pairing, video frames, calibration
targets and specimens (exact geometry), target detection, synthetic target poses.
"""
