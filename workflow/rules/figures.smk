# Figures: one rule per row of the plan's figures.tsv. `python -m fiberpipe.plots FIG` (the module that declares
# FIG, fiberpipe.plots.figure_modules) reads the figure's points table (results/plan/figures/FIG.tsv: parameters and
# analysis files per plotted point) and the analysis outputs (snapshots: one trajectory frame) named there, and
# writes the PNG, the PDF and the plotted numbers (CSV). Captions for the report are in workflow/report/.

# the comparison with the thesis in each caption: the '# thesis:' lines of the figure's CSV (plots/thesis_values.py);
# an object of fixed repr, so that Snakemake sees no changed parameter
from fiberpipe.plots.thesis_values import Caption as ThesisCaption  # noqa: E402


# report category of a figure, by the prefix of its id (fig3_2 -> fig3)
REPORT_CATEGORIES = {"fig3": "Chapter 3", "fig4": "Chapter 4", "figA": "Appendix A"}


for _fig in FIGURE_IDS:  # one rule per figure, so that each has its own inputs and report caption

    rule:
        name:
            f"figure_{_fig}"
        input:
            data=TABLES.figure_inputs.get(_fig, []),  # the analysis outputs (and snapshot trajectories) it plots
            points=TABLES.figures[_fig]["points"],
            code=module_files(TABLES.figures[_fig]["module"]),  # editing a figure script re-makes its figure
        output:
            png=report(
                f"{RESULTS}/figures/{_fig}.png",
                caption=f"../report/{_fig}.rst",
                category=REPORT_CATEGORIES[_fig.split("_")[0]],
                labels={"figure": _fig.replace("fig", "Fig. ").replace("_", "."), "format": "PNG"},
            ),
            pdf=f"{RESULTS}/figures/{_fig}.pdf",
            csv=f"{RESULTS}/figures/{_fig}.csv",
        log:
            f"{RESULTS}/logs/figures/{_fig}.log",
        params:
            figure=_fig,
            args=figure_arguments(_fig),
            thesis=ThesisCaption(_fig),  # the caption's table of the thesis's values (plots/thesis_values.py)
        threads: 1
        conda:
            "../envs/fiberpipe.yaml"
        resources:
            runtime=config["resources"]["figure"]["runtime"],
            mem_mb=config["resources"]["figure"]["mem_mb"],
            cpus_per_task=1,
        shell:
            "MPLBACKEND=Agg python -m fiberpipe.plots {params.figure} --points {input.points} {params.args} "
            "--png {output.png} --pdf {output.pdf} --csv {output.csv} > {log} 2>&1"
