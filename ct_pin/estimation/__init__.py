"""On-line estimation of the payload's mass, CG and inertia (``docs/estimation.md``)."""
