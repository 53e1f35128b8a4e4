"""The world model: shapes, obstacles, collision, plans τ(t), scenarios, noise, referee.

Pure and deterministic. Imports nothing from ``agent``, ``viz`` or ``ringfence``.
"""
