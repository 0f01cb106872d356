import sys

from mjlearn.cli import main

sys.exit(main())
