import sys

from dualopt.cli import main

sys.exit(main())
