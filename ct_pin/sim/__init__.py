"""The simulation: state layout, the compiled step, the one run loop, faults, runs."""
