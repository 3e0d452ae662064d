// Tests for triangulation: to be written.
