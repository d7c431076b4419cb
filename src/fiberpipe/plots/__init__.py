"""Figure scripts of the chapter-3 workflow: ``python -m fiberpipe.plots.fig3_N --spec S.json --png P --pdf F --csv C``.

Each reads the analysis outputs named in its spec (snapshots: one trajectory frame) and writes the figure as PNG
and PDF with the plotted numbers as CSV; see docs/workflow.md.
"""
