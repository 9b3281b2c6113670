site_name: torsionkit
site_description: Powertrain torsional vibration analysis from one drivetrain model
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Python API: python-api.md
  - Gallery: gallery.md
  - Model files: model-format.md
  - Element laws: element-laws.md
  - Linear analysis: linear-analysis.md
  - Engine: engine.md
  - Simulator: simulator.md
  - Harmonic balance: harmonic-balance.md
  - Test data: test-data.md
  - Reports: reports.md
  - Screening: screening.md
  - Nomenclature: nomenclature.md
  - Conventions: conventions.md
  - API reference:
      - Model: api/toolkit.md
      - Linear: api/linear.md
      - Nonlinear: api/nonlinear.md
      - Test data: api/datasets.md
      - Studies: api/studies.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_options:
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
