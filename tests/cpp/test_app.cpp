// Tests for app: to be written.
