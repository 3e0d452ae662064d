// Tests for calibration: to be written.
