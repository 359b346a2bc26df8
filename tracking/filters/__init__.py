"""The filter protocol (filterpy's names), the filter registry, the filterpy EKF/UKF adapters, and the one loop
(:func:`~tracking.filters.loop.run_filters`) that applies masks, the χ² gate, covariance checks and the divergence
test to every registered filter."""
