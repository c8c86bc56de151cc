import sys

from mjtrunk.cli import main

sys.exit(main())
