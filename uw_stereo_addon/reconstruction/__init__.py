"""Layer 4, 3-D from matches: exact refractive triangulation and its uncertainty, dense surfaces
(SGBM on the rectified pair, triangulated exactly), several pairs in one COLMAP model.
"""
