import sys

from archsim.tools.cli import main

sys.exit(main())
