"""``python -m ground.vision``: the ground vision process (ground/vision/service.py)."""
import sys

from .service import main

sys.exit(main())
