"""MCU2: the vision-rate lateral program."""
