# Figures: `python -m fiberpipe.plots.FIG` reads analysis outputs (snapshots: one trajectory frame) and writes
# the PNG, the PDF and the plotted numbers (CSV). Captions for the report are in workflow/report/.


rule figure_spec:
    """What a figure plots (points, labels, analysis files, scale) as JSON, from the config's plan."""
    output:
        f"{RESULTS}/figures/{{fig}}.spec.json",
    params:
        text=figure_spec,
    log:
        f"{RESULTS}/logs/figures/{{fig}}_spec.log",
    localrule: True
    conda:
        "../envs/fiberpipe.yaml"
    script:
        "../scripts/write_text.py"


# the comparison with the thesis in each caption: the '# thesis:' lines of the figure's CSV (plots/thesis_values.py);
# an object of fixed repr, so that Snakemake sees no changed parameter
from fiberpipe.plots.thesis_values import Caption as ThesisCaption  # noqa: E402


# report category of a figure, by the prefix of its id (fig3_2 -> fig3)
REPORT_CATEGORIES = {"fig3": "Chapter 3", "fig4": "Chapter 4", "figA": "Appendix A"}


for _fig in FIGURE_IDS:  # one rule per figure, so that each has its own report caption

    rule:
        name:
            f"figure_{_fig}"
        input:
            data=figure_inputs_for(_fig),
            spec=f"{RESULTS}/figures/{_fig}.spec.json",
            code=figure_code(_fig),  # editing a figure script re-makes its figure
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
            module=f"fiberpipe.plots.{_fig}",
            thesis=ThesisCaption(_fig),  # the caption's table of the thesis's values (plots/thesis_values.py)
        threads: 1
        conda:
            "../envs/fiberpipe.yaml"
        resources:
            runtime=config["resources"]["figure"]["runtime"],
            mem_mb=config["resources"]["figure"]["mem_mb"],
            cpus_per_task=1,
        shell:
            "MPLBACKEND=Agg python -m {params.module} --spec {input.spec} "
            "--png {output.png} --pdf {output.pdf} --csv {output.csv} > {log} 2>&1"
