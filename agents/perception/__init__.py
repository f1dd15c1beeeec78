"""Perception shared by the monitors: floor, segmentation, 3-D measurement, networks, tracking.

Importable without Zenoh (numpy, OpenCV, SciPy, torch only); it never reads the
simulator's ground truth at run time. Training and evaluation live in
`lab.train.perception` and render their labelled data in the simulator.
"""
