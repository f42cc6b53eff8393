"""Layer 1, the exact camera models: pinhole camera (OpenCV distortion), ports, the refractive
camera (exact back- and forward projection), the stereo rig and its files, poses and rotations,
the Fermat reference and the refraction table. Metres, radians, OpenCV camera frames.
"""
