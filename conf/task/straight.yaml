# Ego from the south arm to exit o2 (north): cross the main road.
name: straight
