"""Reports: report.json, statistics, plots (matplotlib, imported lazily) and PLY point clouds."""
