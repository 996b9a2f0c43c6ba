"""Paper 002 section of ``radsfm bench papers``: Table 1 style, radial vs pinhole L-infinity with
the distortion (18) injected into real geometry (``radsfm.bench.known_rotation``)."""

from __future__ import annotations

from radsfm.bench.known_rotation import PAPER_CORNER, table1
from radsfm.bench.papers.common import Context, SectionResult, Table


def section(ctx: Context) -> SectionResult:
    rows = table1(ctx.quick, ctx.seed, ctx.data_root, synthetic=False)
    out = SectionResult(
        "paper002", "known-rotation L-infinity, radial vs pinhole (paper 002 Table 1)"
    )
    out.intro.append(
        "Ground-truth rotations, points and tracks; pixels re-projected with (18), (k1, k2, k3) = "
        "s (-1.5, 0.75, 0.5), s ~ U[0, 1] per image, 0.5 px noise; outlier rounds to 4 px. "
        "3D-RMS after open3d correspondence RANSAC with scaling (threshold 0.1 x the truth's std)."
    )
    table_rows = []
    for r in rows:
        if "skipped" in r:
            out.skipped.append(f"{r['dataset']}: {r['skipped']}")
            continue
        cells = [f"{r['linf_px']:.2f}", f"{r['inliers']}/{r['observations']}",
                 f"{r['rms_all']:.4g}", f"{r['rms_inliers']:.4g}", str(r["lps"]),
                 f"{r['wall_s']:.1f}"]  # fmt: skip
        table_rows.append([r["dataset"], r["model"], *cells])
    for m in ("radial", "pinhole"):
        p = PAPER_CORNER[m]
        table_rows.append(["paper: Corner (9 cams)", m, str(p["linf"]), p["inliers"],
                           str(p["rms_all"]), str(p["rms_inliers"] or "-"), "", ""])  # fmt: skip
    if len(table_rows) == 2:  # no real data: only the paper's row
        return out
    out.tables.append(
        Table(
            "radial vs pinhole",
            [
                "dataset",
                "model",
                "L-inf px",
                "inliers",
                "3D-RMS all",
                "3D-RMS inliers",
                "LPs",
                "wall s",
            ],  # fmt: skip
            table_rows,
            "The paper's datasets are not available here; its first row is shown for scale.",
        )
    )
    out.figures["rows"] = rows
    return out
