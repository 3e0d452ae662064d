// Tests for absolute_orientation: to be written.
