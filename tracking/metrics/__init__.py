"""Consistency and efficiency: NEES / NIS / ANEES / ANIS with χ² intervals, RMSE against the posterior CRLB."""
