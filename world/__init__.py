"""The world process: the simulator (motion, noise, sensing) and the referee of a distributed
run, judging from its own truth (:mod:`world.server`, :mod:`world.cli`), and its outputs.
Imports :mod:`core`, :mod:`net` and :mod:`viz`; never imports :mod:`agent`.
"""
