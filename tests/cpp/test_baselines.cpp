// Tests for baselines: to be written.
