"""The robot: kinematic models and what follows from them alone.

- ``model``: :class:`RobotModel` (DH, modified DH, Hayati's beta), named parameters, TOML I/O;
- ``chain``: the chain interface (DH, modified DH, Hayati, URDF): parameters, elementary motions, capabilities;
- ``files``: built-in names, robot TOML files and URDFs read into a model; ``urdf``: a URDF's serial chain;
- ``kinematics``: vectorised forward kinematics and analytic Jacobians;
- ``ik``: inverse kinematics (position, pose, onto a sphere);
- ``positioner``: an external 1- or 2-axis positioner carrying the gimbal (``positioners/``);
- ``gravity``: gravity torques and the joint deflection of eq. 5.1;
- ``geometry``: a fixture set-up that suits a robot, best-fit rigid transforms;
- ``builtin/``: the built-in robots, one TOML file each, sources cited.
"""
