"""Reports: ``document`` (one HTML file or Markdown with PNGs), ``plots`` (the result's figures),
``robot_plots`` (the robot, the sphere, programs).
"""
