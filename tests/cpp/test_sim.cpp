// Tests for sim: to be written.
