# The documentation site: `make docs` builds it strictly into site/, `make docs-serve` serves it.
# Pages are docs/*.md; the API reference (docs/api/, one page per public module), the rendered
# notebooks and the benchmark report's figure are made at build time by tools/docs_pages.py;
# formulas become MathML at build time (tools/docs_hooks.py).
site_name: servogen
site_description: Robot-control papers turned into fast, trustworthy numeric code
repo_name: servogen
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: true

# Everything that is not a page or a figure stays out of the site (a page outside the nav
# fails the build: validation below).
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - navigation.footer
    - search.suggest
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: Light mode}
  font: false          # no web fonts: the site works offline and in CI
  icon:
    logo: material/robot-industrial

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tasks:
      - Describe a robot: robots.md
      - Generate and call a model:
          - Generating and loading: generate.md
          - The contract: model-api.md
      - Simulate:
          - Running a scenario: simulate.md
          - MuJoCo plant and rendered camera: mujoco.md
      - Sweep: sweeps.md
      - Control laws:
          - laws/README.md
          - The paper's law: laws/arteaga.md
          - Kelly 1996: laws/kelly-1996.md
          - Slotine-Li: laws/slotine-li.md
          - Computed torque: laws/computed-torque.md
          - PD + gravity: laws/pd-gravity.md
      - Identification: identification.md
      - Export a controller to C: c-controller.md
      - Benchmarks: benchmarks.md
      - Robustness: robustness.md
  - Notebooks:
      - 01 The joint-space model: notebooks/01_joint_space_model.ipynb
      - 02 The image-space model: notebooks/02_image_space_model.ipynb
      - 03 Reproducing the paper: notebooks/03_paper_reproduction.ipynb
      - 04 Your own robot: notebooks/04_your_robot.ipynb
  - Gallery: gallery.md
  - Specification:
      - The algorithm and departures D1-D19: algorithm.md
      - Reference robots, camera and scenarios: scenarios.md
      - The controller, sample by sample: runtime.md
  - API reference: api/
  - Contributing: contributing.md

plugins:
  - search
  - gen-files:
      scripts:
        - tools/docs_pages.py
  - literate-nav:
      nav_file: SUMMARY.md
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false          # executed by tools/docs_pages.py (cached in build/notebooks/)
      include_source: true
      ignore_h1_titles: true    # the nav titles above (a heading with a formula makes a poor title)
      allow_errors: false
      cache_dir: build/mkdocs-jupyter   # its HTML cache, beside the executed notebooks
      # formulas are MathML (tools/docs_hooks.py), which removes this script again
      custom_mathjax_url: servogen-no-mathjax.js
  - autorefs:
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_section_style: list
            docstring_options:
              warn_missing_types: false       # types come from the annotations
              warn_unknown_params: true
            extensions:
              - griffe_inherited_docstrings     # an override without a docstring shows its base's
              - tools/docs_griffe.py:SphinxRoles
            filters: public
            show_submodules: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            members_order: source
            group_by_category: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary: true
            scoped_crossrefs: true
            relative_crossrefs: true
            heading_level: 1
            load_external_modules: false

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:      # marks $...$ and $$...$$; tools/docs_hooks.py makes them MathML
      generic: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
  - pymdownx.superfences

extra_css:
  - stylesheets/extra.css

hooks:
  - tools/docs_hooks.py        # formulas to MathML at build time: no MathJax, no network
