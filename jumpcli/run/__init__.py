"""Running a plan: the tracking loop, running jumps, rollouts and their metrics."""
