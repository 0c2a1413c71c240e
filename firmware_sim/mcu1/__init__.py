"""MCU1: the 50 Hz IMU attitude/altitude program."""
