# The documentation site: `mkdocs build --strict` (the [docs] extra) writes it into site/.
site_name: multipoint_ctrl
site_description: Multi-point compliance control of redundant arms, with Pinocchio and Drake.
site_url: ""
repo_name: multipoint_ctrl
docs_dir: docs
site_dir: site
# pages open from file:// as well as from a server; search needs a server (material's offline plugin
# would load its worker shim from unpkg.com, which a closed network cannot reach)
use_directory_urls: false
strict: true
validation:
  links:
    anchors: warn           # a link to a heading that does not exist fails the build too
  nav:
    omitted_files: warn     # so does a page left out of the nav (but those of not_in_nav)
exclude_docs: |
  *.py
  *.json

theme:
  name: material
  font: false               # no Google Fonts: the site works in a closed network
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
  palette:
    scheme: default

extra:
  generator: false         # no link out to the theme's site

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true

hooks:
  - docs/hooks/results_tables.py   # tables of measured figures, from benchmarks/results/*.json
  - docs/hooks/cross_references.py # the docstrings' Sphinx roles as links in the API reference

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

nav:
  - Home: index.md
  - The method: method.md
  - Tutorials:
      - Your first compliance points: tutorials/first-points.md
      - Your own arm: tutorials/own-arm.md
      - Your own Drake diagram: tutorials/own-diagram.md
      - The controller on a real torque loop: tutorials/real-loop.md
      - The FR3 over libfranka: fr3.md
      - The Panda over LCM: tutorials/panda-lcm.md
      - The iiwa in a station: station.md
      - Sweeps on a cluster: tutorials/sweeps.md
  - The paper's experiment: experiment.md
  - Beyond the paper:
      - Obstacles, a spatial arm, continuous gains: beyond.md
      - Compliance under load: load.md
      - Compliance at a measured contact: contact.md
  - Results: results.md
  - API reference:
      - multipoint_ctrl: reference/index.md
      - core: reference/core.md
      - control: reference/control.md
      - kinematics: reference/kinematics.md
      - drake: reference/drake.md
      - franka: reference/franka.md
      - apps: reference/apps.md
  - Changelog: changelog.md
  - Contributing: contributing.md
  - Architecture: architecture.md
