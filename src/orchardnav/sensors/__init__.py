"""Sensor models (simulated GNSS-RTK receiver, sprocket encoders) and measurement records."""
