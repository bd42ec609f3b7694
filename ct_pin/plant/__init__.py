"""The simulated world: rigid-assembly dynamics and the sensors (F/T, object state)."""
