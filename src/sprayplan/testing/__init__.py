"""Tools for testing sprayplan on fields nobody designed it around.

:mod:`.fields` draws realistic missions from a seed (irregular fields, farm obstacles,
no-spray zones, infected plants, homes, tanks), :mod:`.campaign` runs a batch of them
through ``plan`` and ``dry-run`` and scores each from the simulator's own truth.
"""
