"""The working-robot simulator (DESIGN §8): the pybullet site that stands in for the world.

Library (no Zenoh): `site.Site` (physics, robots, cameras, ground truth),
`scenario` (config/scenarios/*.toml), `operator.ScriptedOperator` (a scenario's
plan), `reference_roi`.
Agents: `agent.WorkerSim` and `scripted_operator.ScriptedOperator`. Only colour,
depth, intrinsics, camera poses and the robots' own driver state ever reach a
monitor; segmentation, ids and classes stay in the ground truth.
"""
