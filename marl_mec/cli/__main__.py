"""``python -m marl_mec.cli``: the ``marl-mec`` command."""

import sys

from marl_mec.cli.main import main

sys.exit(main())
