"""On-board state estimators (pure: no clock, no I/O), testable without a session."""
