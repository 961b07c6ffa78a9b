import sys

from bee_gcs.cli import main

sys.exit(main())
