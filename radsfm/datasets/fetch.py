"""Download the public originals of the converted datasets, verified by SHA-256.

``DATASETS`` maps a dataset name to its files: the URL of the original (raw GitHub files at a fixed
commit, as listed in each dataset's SOURCE.md), the path under the data root (the layout of
``../shared/data``, so the converters and ``data-scripts/convert_all.sh`` work on either), the
size and the SHA-256 of the bytes. The BAL problems are fetched as the original plain text (the
shared copy is the same text, xz-compressed; the checksums are of the text).

``fetch(names, root)`` downloads what is missing into ``root`` (a file already present with the
right checksum is kept), through a temporary file renamed into place only after its checksum
matched, so an interrupted or corrupted download leaves nothing behind. Any failure raises
``FetchError`` (a ValueError) with a one-line message; without network it says so. No network is
used at import time.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DATASETS", "Asset", "FetchError", "fetch", "sha256_file", "verify_file"]

DEFAULT_TIMEOUT = 30.0
CHUNK = 1 << 20

_GH = "https://raw.githubusercontent.com"
_ROOTBA = f"{_GH}/NikolausDemmel/rootba_test_data/a78f123acbb52ce1aebf67b5646118b73d38371c"
_APEX = f"{_GH}/amin-abouee/apex-solver/48e1f09c35c568ffbe7ac4a7d19b8d7995df20f4"
_GTSAM = f"{_GH}/borglab/gtsam/0ffe6c930302ebd297484e65e6e8d467c91d26b0/examples/Data"
_CERES = (
    f"{_GH}/ceres-solver/ceres-solver/fe351d5ab8cbc574f33456376bf5aa90d3162d5d/data/"
    "libmv-ba-problems"
)
_OSFM = f"{_GH}/mapillary/OpenSfM/238744cdf3b5d50149c50d136a87f7fea25ad5cd/data/berlin"


class FetchError(ValueError):
    """A download or checksum failure (one-line message)."""


@dataclass(frozen=True)
class Asset:
    url: str
    path: str  # relative to the data root
    size: int
    sha256: str


DATASETS: dict[str, tuple[Asset, ...]] = {
    "bal": (
        Asset(
            f"{_ROOTBA}/bal/ladybug/problem-49-7776-pre.txt",
            "bal/ladybug/problem-49-7776-pre.txt",
            1785529,
            "96ca2845519d89d0727953d983427ab38a42c54991cd4d73e46a4221da3c61b4",
        ),
        Asset(
            f"{_APEX}/data/bundle_adjustment/problem-21-11315-pre.txt",
            "bal/trafalgar/problem-21-11315-pre.txt",
            2194052,
            "0bcfc23085f68ef80c5166908bad49df9b2983e2b9b86f98796db9c858b60e10",
        ),
    ),
    "bundler-balbianello": (
        Asset(
            f"{_GTSAM}/Balbianello.out",
            "bundler-balbianello/Balbianello.out",
            70747,
            "ac0c2338b12fb15f286e6a7830c81bf7d6c84f3dfb030ce164cc6fbc9fffe7d0",
        ),
        *(
            Asset(
                f"{_GTSAM}/Balbianello/BalbianelloMedium-{n}.jpg",
                f"bundler-balbianello/images/BalbianelloMedium-{n}.jpg",
                size,
                digest,
            )
            for n, size, digest in (
                (1, 102899, "420db7f69ee7a1e2ac24dee66723fed738e8fe90e158fd1a174da3245137fd5a"),
                (2, 93154, "6aee777d0b0bb76a94d995c19f9322d5296a8303099e772dd620dec61696a341"),
                (3, 102182, "979269582e53d847deebcbd038fca9e0d56e183142059802594502a005ef2b0d"),
                (4, 96414, "6b6b0420f2078031e31cf4db8627b7e4cbb099d33c72cc3c033944e9b7ca458d"),
                (5, 85882, "af87dafcfa6dfcbd108c524e5b1f91e15fe983537a2f9fb032705c61c498a236"),
            )
        ),
    ),
    "libmv-tears-of-steel": tuple(
        Asset(f"{_CERES}/{name}", f"libmv-tears-of-steel/{name}", size, digest)
        for name, size, digest in (
            (
                "problem_01.bin",
                104514,
                "4eb04540c68c3e112cfbb2c000cc8acffecaaa7e89f00c1d58fda93b3a2c4e4c",
            ),
            (
                "problem_02.bin",
                291550,
                "3f47aef21135974918006a36c38653b747480326cddd2cd87810389e274a382b",
            ),
            (
                "problem_03.bin",
                125582,
                "02c48bbf3d372917b31c8ff5c049d35406e45d065defb22b24b030bf55394348",
            ),
            ("Readme.txt", 287, "1313c52c735681bb06955f5526680e4bddbfa54ffef2dd62c977af0825fcd3c1"),
        )
    ),
    "opensfm-berlin": tuple(
        Asset(f"{_OSFM}/{name}", f"opensfm-berlin/{name}", size, digest)
        for name, size, digest in (
            (
                "reconstruction_example.json",
                477360,
                "7dfc2f48ffad36092e0f0b21d1e7275b8cf047a3183d874c460a52fa79469425",
            ),
            (
                "tracks_example.csv",
                204020,
                "a523dea2c86a6527484cbbae907c2092201bbd225c71b429c7b3e10788eb3b1e",
            ),
            (
                "images/01.jpg",
                1414236,
                "4b3fbfb5d2bda883f7e971535fb71ecb7b45c8fcda35606c6d856e1fb923ffce",
            ),
            (
                "images/02.jpg",
                1267989,
                "d21b2fd5a3b41b9f244a6317400a8e4a44609dd318213598c2e894f9ead9141a",
            ),
            (
                "images/03.jpg",
                1148129,
                "afec918e18fcf5ec6a66c5e3b2185117d3a04b583c31e8a1371f195a38b45501",
            ),
        )
    ),
}


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def verify_file(path: str | Path, sha256: str) -> None:
    """Raises FetchError unless ``path`` exists and its SHA-256 is ``sha256``."""
    path = Path(path)
    if not path.is_file():
        raise FetchError(f"{path} does not exist")
    got = sha256_file(path)
    if got != sha256.lower():
        raise FetchError(f"checksum mismatch for {path}: sha256 {got}, expected {sha256.lower()}")


def _reason(e: BaseException) -> str:
    r = getattr(e, "reason", None) or e
    return str(r).strip() or type(r).__name__


def _download(asset: Asset, target: Path, timeout: float, opener: Callable) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.download-{uuid.uuid4().hex[:8]}")
    try:
        try:
            with opener(asset.url, timeout=timeout) as resp, open(tmp, "wb") as out:
                for block in iter(lambda: resp.read(CHUNK), b""):
                    out.write(block)
        except urllib.error.HTTPError as e:
            raise FetchError(f"cannot download {asset.url}: HTTP {e.code} {e.reason}") from None
        except (urllib.error.URLError, TimeoutError, ConnectionError) as e:
            raise FetchError(
                f"cannot download {asset.url}: {_reason(e)} (no network? the datasets can also "
                "be copied by hand, see each dataset's SOURCE.md)"
            ) from None
        except OSError as e:
            raise FetchError(f"cannot download {asset.url}: {_reason(e)}") from None
        verify_file(tmp, asset.sha256)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def fetch(
    names: Iterable[str] | None,
    root: str | Path,
    timeout: float = DEFAULT_TIMEOUT,
    datasets: dict[str, tuple[Asset, ...]] | None = None,
    opener: Callable | None = None,
) -> dict[str, list[str]]:
    """Downloads the files of the datasets ``names`` (None: all) into ``root``; returns
    {"downloaded": [...], "present": [...]} (relative paths). A file already present with the
    right checksum is kept; one present with a wrong checksum is an error (never overwritten).
    ``datasets`` / ``opener`` replace ``DATASETS`` / ``urllib.request.urlopen`` (tests)."""
    datasets = DATASETS if datasets is None else datasets
    opener = urllib.request.urlopen if opener is None else opener
    names = list(datasets) if names is None else list(names)
    unknown = [n for n in names if n not in datasets]
    if unknown:
        raise FetchError(
            f"unknown dataset {', '.join(unknown)} (known: {', '.join(sorted(datasets))})"
        )
    if not (timeout > 0):
        raise FetchError(f"timeout must be > 0 seconds, got {timeout!r}")
    root = Path(root)
    done: dict[str, list[str]] = {"downloaded": [], "present": []}
    for name in names:
        for asset in datasets[name]:
            target = root / asset.path
            if target.exists():
                try:
                    verify_file(target, asset.sha256)
                except FetchError as e:
                    raise FetchError(f"{e}; remove it to download it again") from None
                done["present"].append(asset.path)
                continue
            _download(asset, target, timeout, opener)
            done["downloaded"].append(asset.path)
    return done
