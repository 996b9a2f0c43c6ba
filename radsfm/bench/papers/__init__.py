"""`radsfm bench papers`: reproductions of the papers' real-data tables on real data.

One module per paper (``paper000``: ITD vs IT, Tables 2-5 of Kukelova & Larsson 2019;
``paper001``: checkerboard calibration, Tables 4-5 of Larsson et al. 2019), each exposing
``section(ctx) -> SectionResult``; ``report`` holds the registry of sections (``SECTIONS``)
and writes ``OUT/report.md``, ``OUT/report.json`` and ``OUT/plots/*.png``.
"""

from radsfm.bench.papers.common import Context, SectionResult, Table
from radsfm.bench.papers.report import SECTIONS, Section, run_papers

__all__ = ["SECTIONS", "Context", "Section", "SectionResult", "Table", "run_papers"]
