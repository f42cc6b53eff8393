"""Layer 0, files: atomic writes (temp file + rename), CSV tables, PLY surfaces, array shape checks.
Imports nothing of the core but ``errors``.
"""
