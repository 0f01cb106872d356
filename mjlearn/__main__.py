"""`python -m mjlearn`: the same program as the `mjlearn` command."""

import sys

from mjlearn.cli import main

sys.exit(main())
