# trl-torchrl trainer config. The schema (trl_torchrl/config.py) documents every field and rejects unknown keys.
#   python -m trl_torchrl.train task=left algo=dueling
#   python -m trl_torchrl.train task=left transfer.source=straight
defaults:
  - schema
  - task: left
  - algo: dueling
  - transfer: default
  - env: paper
  - logger: csv
  - _self_

seed: 0
device: auto
runs_dir: runs
run_name: ""

hydra:
  run:
    # Deterministic per (task, algo, transfer, seed): a rerun finds its own directory (resume, or a clear error).
    dir: ${runs_dir}/${trl_run_name:${run_name},${task.name},${algo.name},${transfer.source},${transfer.checkpoint},${transfer.init},${seed}}
  sweep:
    dir: ${runs_dir}
    subdir: ${trl_run_name:${run_name},${task.name},${algo.name},${transfer.source},${transfer.checkpoint},${transfer.init},${seed}}
  job:
    chdir: false
