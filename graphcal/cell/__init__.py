"""The robot's cell and the collision check: the cell file, the robot's links as capsules, coal's distances."""
