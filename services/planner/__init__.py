"""The planner service (scout side): scout traversability, G_S, gains, NBV selection, the phases."""
