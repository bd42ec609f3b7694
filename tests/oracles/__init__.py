"""Test oracles: independent numpy implementations of a control step and of the run loop.

The package computes every stage once, compiled (``ct_pin``); these modules compute the same
quantities again, written differently (numpy array algebra and Pinocchio's own algorithms where
the package writes loops out), so that the equivalence tests compare two implementations. They
are test code only: nothing in ``ct_pin`` imports them.
"""
