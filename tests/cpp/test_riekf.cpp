// Tests for riekf: to be written.
