// Tests for tum: to be written.
