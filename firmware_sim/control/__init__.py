"""Control primitives shared by the MCU programs."""
