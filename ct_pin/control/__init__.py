"""The controller: reference model, object wrench, allocation, per-drone controllers, FL."""
