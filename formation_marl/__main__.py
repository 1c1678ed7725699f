import sys

from formation_marl.cli import main

sys.exit(main())
