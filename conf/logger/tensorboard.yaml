# TensorBoard event files under <run>/logs/: tensorboard --logdir runs
backend: tensorboard
