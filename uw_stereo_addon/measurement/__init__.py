"""Layer 6 (above calibration, layer 5): lengths, heights and planes from clicks with their
uncertainty, click checks and refinement, photometric fits of a specimen's base plane and top.
"""
