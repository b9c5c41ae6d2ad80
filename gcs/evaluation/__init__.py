"""Issue 6, policy quality: baselines, the hindsight optimum and random scenarios, all run on
the station's fast path (the same mission rules as a flown run)."""
