# The intersection of Section III: 20 Hz simulation, one decision per second, 15 s episodes, 10 initial
# surrounding vehicles and a new one with probability 0.6 each second (highway-env's values; the paper gives
# N = 15 observed vehicles). Any other highway-env key goes under extra, e.g. env.extra={vehicles_count: 10}.
action: accel
num_workers: 1
backend: highway  # or batched: env.batch_size scenes in one simulator (trl_torchrl/envs/batched)
batch_size: 1
kernel: auto  # batched only: numba (compiled frames, CPU), torch (tensor ops, any device); auto: numba on CPU
collector: sync  # or async: num_workers highway-env processes step without waiting for each other (MultiAsyncCollector)
duration: 15
simulation_frequency: 20
spawn_probability: 0.6
initial_vehicle_count: 10
relative: false
extra: {}
