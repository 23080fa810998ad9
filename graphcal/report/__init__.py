"""Reports: ``document`` (one HTML file or Markdown with PNGs), ``plots`` (a calibration's figures),
``result_figures`` (the other results' figures), ``robot_plots`` (the robot, the sphere, programs).
"""
