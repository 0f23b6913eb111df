# Ego from the south arm to exit o1 (west): turn left, lowest priority.
name: left
