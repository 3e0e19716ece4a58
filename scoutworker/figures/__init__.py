"""Pictures: a mission (:mod:`.mission`) and the mission record read back from a recording (:mod:`.recording`)."""
