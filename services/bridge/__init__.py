"""The bridge service: owns the (simulated) robot, publishes scans, executes the planner's goals."""
