"""Speed, memory and wire budgets, measured and printed: the planning stack (:mod:`.planner`), Zenoh against one
process (:mod:`.wire`), bare Zenoh (:mod:`.zenoh_ping`)."""
