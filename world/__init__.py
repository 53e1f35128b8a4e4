"""The world model: shapes, obstacles, collision, plans τ(t), scenarios, noise, referee.

The model is pure and deterministic; the world process of a distributed run (``server``,
``cli``) and the wire format, keys and messages it shares with the robots live here too.
Imports nothing from ``agent``, ``viz`` or ``ringfence``.
"""
