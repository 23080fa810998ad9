"""The robot's cell and the collision check.

- ``description``: the cell file (floor, boxes, cylinders, the fixture's stand, the rod, the ball, the tool);
- ``bodies``: the robot's links as capsules along its chain, the tool, the ball and the rod;
- ``urdf_geometry``: a URDF robot's own collision geometry as coal shapes;
- ``check``: distances from coal, at every target and along the motion between them;
- ``segments``: distances between segments, vectorised (the broad phase's bound of two capsules).
"""
