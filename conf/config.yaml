# trl-torchrl trainer config. The schema (trl_torchrl/config.py) documents every field and rejects unknown keys.
#   python -m trl_torchrl.train task=left algo=dueling
#   python -m trl_torchrl.train task=left transfer.source=straight
#   python -m trl_torchrl.train task=left recipe=paper   (the paper's agent as stated: MLP, no clock)
#   python -m trl_torchrl.train -m +experiment=paper_training experiment.scale=0.1   (conf/experiment/)
defaults:
  - schema
  - task: left
  - algo: dueling
  - transfer: default
  - env: paper
  - logger: csv
  # recipe=attention (default): ego-attention Q-net + the clock; recipe=paper: the paper's MLP agent (conf/recipe/)
  - recipe: attention
  # -m sweeps run their jobs in parallel on the local cores (n_jobs=-1); each job uses one thread.
  - override hydra/launcher: joblib
  - _self_

seed: 0
device: auto
runs_dir: runs
run_name: ""

hydra:
  run:
    # Deterministic per (task, algo, transfer, seed): a rerun finds its own directory (resume, or a clear error).
    dir: ${runs_dir}/${trl_run_name:${run_name},${task.name},${algo.name},${transfer.source},${transfer.checkpoint},${transfer.init},${seed},${train.seeds},${env.version}}
  sweep:
    dir: ${runs_dir}
    subdir: ${trl_run_name:${run_name},${task.name},${algo.name},${transfer.source},${transfer.checkpoint},${transfer.init},${seed},${train.seeds},${env.version}}
  job:
    chdir: false
  callbacks:
    # -m: a launcher whose extra is not installed, or a Ray address that does not answer, stops the sweep
    # with a one-line error before any job starts (trl_torchrl/launchers.py).
    launcher_check:
      _target_: trl_torchrl.launchers.LauncherCheck
