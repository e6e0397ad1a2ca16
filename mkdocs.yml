site_name: auvplan
site_description: Time-optimal trajectories for autonomous underwater vehicles
docs_dir: docs
site_dir: site
strict: true
nav:
  - Overview: index.md
  - The command line: cli.md
  - Vehicles and missions: missions.md
  - Configuration reference: configuration.md
  - The model: model.md
  - The methods: methods.md
  - Result files: format.md
  - Validation: validation.md
  - Performance: performance.md
  - API: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true
            heading_level: 2
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
