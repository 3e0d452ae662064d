// Tests for tracker: to be written.
