site_name: csid_jax
site_description: Differentiable control/structure integrated design of a flexible spacecraft in JAX.
repo_name: csid_jax
docs_dir: docs
strict: true
# The Scenario page's table of fields, defaults and units, generated from the code.
hooks:
  - tools/mkdocs_hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
  # The getting-started page shows the README's quick start and the own-spacecraft page
  # the example's scenario file, included from the files themselves.
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
  - toc:
      permalink: "¤"
      toc_depth: 3

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are Markdown with bold "**Arguments:**" / "**Returns:**"
            # labels, not Google or NumPy sections: render them as they are.
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_root_members_full_path: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            line_length: 88
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2
            show_if_no_docstring: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

# The measured figures' source file (tools/figures.py), not a page.
exclude_docs: |
  /figures.toml

not_in_nav: |
  /sweep_report_baseline.md
  /data/test_durations.md

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own spacecraft: own-spacecraft.md
  - Your own spacecraft in 3-D: own-spacecraft-3d.md
  - Several appendages: appendages.md
  - The model: model.md
  - Robust design: robust.md
  - API reference:
      - Scenario and design: api/scenario.md
      - Beam FEA: api/fea.md
      - Dynamics: api/dynamics.md
      - Simulation: api/simulation.md
      - The 3-D model: api/spatial.md
      - Several appendages: api/appendages.md
      - Robust design: api/robust.md
      - Performance index: api/performance.md
      - Optimization: api/optimization.md
      - Runtime: api/runtime.md
  - The paper's study:
      - Running the sweep: sweep.md
      - Results: results.md
      - Sweep report: sweep_report.md
      - Optimizer comparison: optimizer_comparison.md
  - Beyond the paper:
      - Overview: studies.md
      - Paper check: studies/paper-check/paper_check.md
      - Sensitivity: studies/sensitivity/sensitivity.md
      - Orbit: studies/orbit/orbit.md
      - Pareto front: studies/pareto/pareto.md
      - 3-D slews: studies/slew3d/slew3d.md
      - Robust design: studies/robust/robust.md
      - Actuators: studies/actuators/actuators.md
      - The reference slew: studies/reference.md
      - "The reference slew: the report": studies/reference/report.md
  - Performance:
      - Benchmarks: benchmarks.md
      - Where the time goes: performance.md
      - CasADi peer: casadi_peer.md
      - Basilisk peer: basilisk_peer.md
  - Extending: extending.md
  - Tests: tests.md
