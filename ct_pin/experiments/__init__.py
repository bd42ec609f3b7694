"""Studies built on runs: allocator comparison and parameter sweeps."""
