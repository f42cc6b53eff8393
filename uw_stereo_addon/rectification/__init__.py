"""Layer 3, virtual pinhole images: correction maps of the underwater images, stereo rectification,
the exact inverse back to the ORIGINAL pixels, rectified image sets on disk.
"""
