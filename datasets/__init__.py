"""Datasets bundled with graphcal, importable as ``graphcal.bundled``; ``regenerate`` writes them again."""
