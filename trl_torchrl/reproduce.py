"""The study's command line: `python -m trl_torchrl.reproduce --help` (the tool is `apps/reproduce.py`)."""

import sys

from trl_torchrl.errors import interrupted

if __name__ == "__main__":
    try:
        from trl_torchrl.apps.reproduce import main  # a Ctrl-C while it imports torch is answered the same way

        main()
    except KeyboardInterrupt:
        interrupted("trl_torchrl.reproduce", sys.argv[1:], "goes on: its finished runs are skipped, its stopped ones "
                    "resume from their last checkpoint, and the cross-evaluations done are kept")
