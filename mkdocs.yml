# The documentation site: `make docs` builds it into build/site with --strict (a broken link, a
# missing page or an unresolved API reference fails); tests/test_docs.py does the same.
site_name: rths
site_description: A distributed runtime for real-time hybrid simulation (RTHS) of structures
repo_name: rths
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: indigo
nav:
  - Home: index.md
  - Using rths:
      - The Python API: python.md
      - The operator's console: console.md
      - Ground motion: ground_motion.md
      - Labs far apart: distributed.md
      - Faults: faults.md
  - Models and numerics:
      - Integrators and structural models: integrators.md
      - RC column calibration: rc_column_calibration.md
      - The UDP frame: udp_frame.md
  - Benchmarks: benchmarks.md
  - Gallery: gallery.md
  - Architecture: architecture.md
  - API reference: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
validation:
  omitted_files: info  # a page not in the nav is still built (other branches add pages)
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
