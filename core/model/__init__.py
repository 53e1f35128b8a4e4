"""The world model: shapes ``ρ = g(φ, q_C)``, obstacles and planar geometry, collision and
clearance, plans ``τ(t)``, the scenario (config), the mission's set-up and the referee's
measures. Pure and deterministic; imports nothing else of ringfence."""
