# Software of every rule (used with `snakemake --sw-deployment-method conda`); without it the rules use the
# environment snakemake runs in, where fiberpipe must be installed (pip install -e .).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - numpy>=1.26
  - scipy
  - pyyaml>=6
  - xarray>=2024.1
  - netcdf4>=1.6
  - networkx>=3
  - matplotlib>=3.8
  - pip
  - pip:
      - -e ../..
