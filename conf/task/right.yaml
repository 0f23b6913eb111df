# Ego from the south arm to exit o3 (east): turn right.
name: right
