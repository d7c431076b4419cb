"""Fig. 3.10: snapshots of a nematic-at-rest suspension sheared at several Pe (see snapshots_shear)."""
from .snapshots_shear import main

if __name__ == "__main__":
    raise SystemExit(main())
