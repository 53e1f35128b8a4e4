"""The shells on top: the command line, the launcher of a distributed run, the in-process
simulation and ``ringfence report``. May import every other package."""
