"""Node transports: each runs in its own thread and puts events on the node's queue."""
