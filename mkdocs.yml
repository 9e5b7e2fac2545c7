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
  - shape_code.md
  - Reference:
      - reference/index.md
      - star_retarget: reference/star_retarget.md
      - retarget: reference/retarget.md
      - io: reference/io.md
      - geometry: reference/geometry.md
      - losses: reference/losses.md
      - metrics: reference/metrics.md
      - model: reference/model.md
