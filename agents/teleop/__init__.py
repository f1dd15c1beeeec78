"""`team teleop`: the operator's keyboard in a terminal, driving the working robot.

Keys drive the base, move the arm's joints, open and close the gripper, and take
the local robot on a lease (DESIGN §7, operator override). Commands go out over
Zenoh at a steady rate while the teleop runs, so the simulator's deadman stops
the robot within its timeout when the operator (or this process) goes away.

`control` is the pure key -> command state machine; `terminal` the raw-mode
keyboard; `cli` the loop that joins them to the bus.
"""
