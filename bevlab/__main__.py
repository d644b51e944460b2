import sys

from bevlab.cli import main

sys.exit(main())
