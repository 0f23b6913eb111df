"""The study's command line: `python -m trl_torchrl.reproduce --help` (the tool is `apps/reproduce.py`)."""

from trl_torchrl.apps.reproduce import main

if __name__ == "__main__":
    main()
