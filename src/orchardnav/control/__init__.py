"""Path-tracking controllers and the steering -> tracks mapping."""
