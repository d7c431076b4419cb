"""Fig. 3.11: snapshots of a nematic-at-rest suspension sheared at several Pe (see snapshots_shear)."""
from . import snapshots_shear


def main(argv=None) -> int:
    return snapshots_shear.main(argv, figure="fig3_11")


if __name__ == "__main__":
    raise SystemExit(main())
