import sys

from .node import main

sys.exit(main(sys.argv))
