# CSV scalars under <run>/logs/ (episodes.csv is always written).
backend: csv
