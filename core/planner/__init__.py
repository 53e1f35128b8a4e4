"""Planning: exact DIMT steering, the modified DIMT-RRT and its compiled kernels, one robot's
obstacle knowledge and planning rounds. Imports :mod:`core.model` only."""
