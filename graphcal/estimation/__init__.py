"""Estimation: solve options, noise models, the factor graph, Levenberg-Marquardt, results, identifiability, scale."""
