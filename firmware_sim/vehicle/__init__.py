"""firmware_sim/vehicle."""
