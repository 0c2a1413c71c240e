"""Seed 002's quadrotor as a session vehicle (`[vehicle] kind = "quadrotor"`).

The library parts (`firmware_sim.vehicle.quadrotor`, `quadrotor_sensors`, `ground_robot`,
`firmware_sim.estimation.quadrotor_ekf`, `firmware_sim.control.successive_loops`) composed
into a vehicle on the session's scheduler: `config` (the `[quadrotor]` section), `parts`
(plant, IMU, altimeter, downward camera, ground robot — each with its task table), `onboard`
(the on-board computer: EKF of Algorithm 2 + successive loops), `telemetry` (what crosses
MAVLink), `probe` (truth.csv with the target, tracking error, ekf.csv) and `vehicle` (the
composition `firmware_sim.kinds` names). docs/seed002_quadrotor.md says what runs where.
"""
