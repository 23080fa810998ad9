"""Studies built on many solves: sensitivity (Tables 3.2-3.8), dynamics comparison, cross-validation, Table 4.2."""
