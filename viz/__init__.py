"""Viewers and plots for ct-pin runs (meshcat live view and replay, matplotlib figures).

The core package never imports this at module level.
"""
