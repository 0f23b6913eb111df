"""The evaluation command line: `python -m trl_torchrl.evaluate --help` (the tool is `apps/evaluate.py`; the library
it uses is `trl_torchrl.evaluation`)."""

import sys

from trl_torchrl.errors import interrupted

if __name__ == "__main__":
    try:
        from trl_torchrl.apps.evaluate import main  # a Ctrl-C while it imports torch is answered the same way

        main()
    except KeyboardInterrupt:  # its tables are written last, once every cell is done: none are half-written
        interrupted("trl_torchrl.evaluate", sys.argv[1:], "evaluates again from the first cell")
