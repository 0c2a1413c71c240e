"""The octorotor's computers as processes of their own (issue 18, `session.topology =
"per_computer"`): `plant` (airframe, IMU, cameras, probe), `mcu1`, `mcu2`; started and kept
in lockstep by `tools/per_computer.py`. Entry point: `python -m firmware_sim.computers ROLE`.
"""
