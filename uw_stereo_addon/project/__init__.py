"""Layer 7, the main job on a project folder: settings (config), clicks, results and tables, the
job that calibrates, corrects, measures and reconstructs.
"""
