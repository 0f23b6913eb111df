# trl-torchrl trainer config. The schema (trl_torchrl/config.py) documents every field and rejects unknown keys.
#   python -m trl_torchrl.train task=left algo=dueling
#   python -m trl_torchrl.train task=left transfer.source=straight
#   python -m trl_torchrl.train task=left recipe=paper run_name=left_dueling_paper_seed0   (the paper's agent as
#     stated: MLP, no clock; its own run_name, as the default name does not tell the recipes apart)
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
  # the trainer prints; Hydra's default job logging would leave an empty train.log in every run directory
  - override hydra/job_logging: stdout
  - _self_

seed: 0  # seeds torch, the env's scene stream and the replay sampler; part of the run's directory name
device: auto  # learner device: cuda when present, else cpu (the env stays on CPU)
runs_dir: runs  # where runs are written, and where transfer.source looks for its expert
run_name: ""  # the run's directory name; "": <task>[-v2]_<algo>_<scratch | tl-<source>[-init]>_seed<seed>

hydra:
  run:
    # Deterministic per (task, algo, transfer, seed): a rerun finds its own directory (resume, or a clear error).
    dir: ${runs_dir}/${trl_run_name:}
  sweep:
    dir: ${runs_dir}  # -m: jobs beside single runs (+experiment=...: under runs_dir/<experiment>)
    # each job's directory is named as its single run's: a sweep skips or resumes the runs already there
    subdir: ${trl_run_name:}
  # each command's composed config and overrides in a directory of its own: one that is refused, skipped or
  # continues the run never replaces the record of the command that started it
  output_subdir: .hydra/${now:%Y-%m-%d_%H-%M-%S-%f}
  job:
    chdir: false  # stay in the launch directory, so relative paths (runs_dir, transfer.checkpoint) keep their meaning
  callbacks:
    # -m: a launcher whose extra is not installed, or a Ray address that does not answer, stops the sweep
    # with a one-line error before any job starts (trl_torchrl/launchers.py).
    launcher_check:
      _target_: trl_torchrl.launchers.LauncherCheck
