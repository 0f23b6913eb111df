# The intersection of Section III. The paper's settings (20 Hz simulation, one decision per second, 15 s episodes,
# 10 initial surrounding vehicles, a new one with probability 0.6 each second, N = 15 observed vehicles) are stated
# once, in trl_torchrl/envs/paper.py; the schema (trl_torchrl/config.py) takes env.duration,
# env.simulation_frequency, env.spawn_probability and env.initial_vehicle_count from there. Any other highway-env key
# goes under extra, added key by key: +env.extra.observation.vehicles_count=10 (extra starts empty, hence the +).
action: accel  # the paper's eq. 21: {-5, 0, +5} m/s^2; meta: highway-env's SLOWER / IDLE / FASTER
version: v0  # highway-env's intersection-v0, the paper's; v2: other vehicles also find front vehicles on connected lanes
num_workers: 1  # highway backend: env processes stepped in parallel; 1 stops and resumes exactly
backend: batched  # env.batch_size scenes in one simulator (trl_torchrl/envs/batched); or highway, the reference
batch_size: null  # null: 64 scenes on the batched backend; highway-env batches with num_workers
kernel: auto  # batched only: numba (compiled frames, CPU), torch (tensor ops, any device); auto: numba on CPU
collector: sync  # or async: num_workers highway-env processes step without waiting for each other (MultiAsyncCollector)
relative: false  # the paper's absolute x, y, vx, vy; true: other vehicles' relative to the ego
see_behind: false  # true: observe vehicles more than two lengths behind the ego too (highway-env's see_behind)
extra: {}  # any other highway-env config key, merged over the paper's
