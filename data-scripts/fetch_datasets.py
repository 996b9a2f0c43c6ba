#!/usr/bin/env python3
"""Download the public originals of the converted datasets (thin shell over radsfm.datasets.fetch).

    python data-scripts/fetch_datasets.py ROOT [DATASET ...] [--timeout SECONDS] [--list]

Datasets: bal, bundler-balbianello, libmv-tears-of-steel, opensfm-berlin (default: all). Files go
to ROOT/<dataset>/... (the layout of ../shared/data, which data-scripts/convert_all.sh converts),
each verified by SHA-256 before it is renamed into place; files already present with the right
checksum are kept. Needs network access; without it, fails with a one-line message.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", metavar="ROOT", nargs="?")
    ap.add_argument("datasets", metavar="DATASET", nargs="*")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per connection (30)")
    ap.add_argument("--list", action="store_true", help="list the datasets and their files")
    args = ap.parse_args(argv)
    try:
        from radsfm.datasets.fetch import DATASETS, FetchError, fetch
    except ImportError as e:
        print(
            f"error: cannot import radsfm ({e}); install it with pip install -e .", file=sys.stderr
        )
        return 1
    if args.list:
        for name, assets in DATASETS.items():
            print(f"{name}: {len(assets)} files, {sum(a.size for a in assets)} bytes")
            for a in assets:
                print(f"  {a.path}  <- {a.url}")
        return 0
    if not args.root:
        ap.error("ROOT is required (unless --list)")
    try:
        done = fetch(args.datasets or None, args.root, timeout=args.timeout)
    except (FetchError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 1
    print(
        f"{args.root}: downloaded {len(done['downloaded'])} files, {len(done['present'])} already "
        "present (all checksums verified)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
