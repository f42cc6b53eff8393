"""Surveys: the per-pair steps (dense surface, measurements of a detector's seeds) over every pair
of a survey's stereo sets, as tasks on a Dask cluster (a local one by default), resumable, with a
table of every measurement. docs/surveys.md."""
