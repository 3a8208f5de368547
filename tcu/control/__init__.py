"""Controllers: PI building block, fuzzy gain scheduling, shift-force strategies, speed sync."""
