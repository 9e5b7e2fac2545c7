site_name: star-retarget
site_description: STaR motion retargeting on the CPU, penetration- and consistency-aware.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              # STYLE §3 documents a pair as one entry ("a, b: (..., 4) quaternions").
              warn_unknown_params: false
              warn_missing_types: false
            # The reference lists a package's public names: those in its __all__.
            filters: public
            show_submodules: false
            show_if_no_docstring: true
            members_order: alphabetical
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The methods: methods.md
  - Training: training.md
  - The benchmark: benchmark.md
  - Formats and rigs: formats.md
  - Feet and root: feet-and-root.md
  - Batch and Ray: batch.md
  - Render and viewer: render.md
  - Blender add-on: blender.md
  - ONNX and streaming: onnx.md
  - Robustness: robustness.md
  - Development: development.md
  - Reference:
      - reference/index.md
      - star_retarget: reference/star_retarget.md
      - star_retarget.retarget: reference/retarget.md
      - star_retarget.io: reference/io.md
      - star_retarget.rig: reference/rig.md
      - star_retarget.geometry: reference/geometry.md
      - star_retarget.losses: reference/losses.md
      - star_retarget.metrics: reference/metrics.md
      - star_retarget.model: reference/model.md
      - star_retarget.batch: reference/batch.md
  - Results:
      - results/index.md
      - "2026-12-24: star_optimize tuning": results/star-optimize.md
      - "2026-12-24: training speed": results/training.md
      - "2026-12-24: shape codes": results/shape-code.md
      - "2026-12-24: speed and memory": results/speed.md
      - "2026-12-15: feet and root": results/feet-and-root.md
      - "2026-12-15: fuzzing": results/fuzzing.md
