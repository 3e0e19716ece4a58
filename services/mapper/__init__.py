"""The mapper service: integrates scans into the ternary occupancy grid and publishes map patches."""
