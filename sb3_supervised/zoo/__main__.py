import sys

from sb3_supervised.zoo.entry import main

sys.exit(main())
