"""The evaluation command line: `python -m trl_torchrl.evaluate --help` (the tool is `apps/evaluate.py`; the library
it uses is `trl_torchrl.evaluation`)."""

from trl_torchrl.apps.evaluate import main

if __name__ == "__main__":
    main()
