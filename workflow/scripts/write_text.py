"""Snakemake script of the `scene` and `batch_scene` rules: write params.text to the output, note it in the log."""
from pathlib import Path

snakemake = globals()["snakemake"]
out = Path(snakemake.output[0])
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(snakemake.params.text)
Path(snakemake.log[0]).write_text(f"wrote {out} ({len(snakemake.params.text)} characters)\n")
