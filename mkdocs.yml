# The HandSculpt manual: `scripts/docs` builds it into build/site (strict: a broken link, an
# anchor that does not resolve, a page outside the nav or an undocumented public name fails).
site_name: HandSculpt
site_description: Sculpt meshes in Blender with a glove, a webcam or a hand tracker, through a parametric hand surface
repo_url: https://github.com/handsculpt/handsculpt
docs_dir: docs
site_dir: build/site
exclude_docs: |
  hooks/
  performance-table.md
  overrides/
strict: true
use_directory_urls: false

theme:
  name: material
  # The theme's templates that the site changes (the repository link: see its comment).
  custom_dir: docs/overrides
  # The system's fonts: Material's default loads Roboto from fonts.googleapis.com, and the
  # manual is read offline too (the browser check fails any request that leaves the site).
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - toc.follow
    - content.code.copy
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            show_source: false
            show_root_heading: true
            members_order: source
            docstring_style: sphinx
            show_if_no_docstring: true
            filters: ["!^_"]
            # A module constant's comment is its docstring (docs/hooks/comment_docstrings.py).
            # The compiled core joins the sources read from python/ (docs/hooks/compiled_core.py).
            extensions:
              - docs/hooks/comment_docstrings.py:CommentDocstrings
              - docs/hooks/compiled_core.py:CompiledCore

hooks:
  - docs/hooks/generated.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn

nav:
  - Home: index.md
  - Getting started:
      - Install: install.md
      - First sculpt: first-sculpt.md
  - Live input:
      - Sources: sources.md
      - Calibration: calibration.md
      - Leap Motion and VMC: live-trackers.md
      - Webcam: camera.md
      - Webcam in Blender: camera-blender.md
      - Two hands: two-hands.md
      - Panel reference: panel.md
  - Recordings:
      - Logs (HSLOG): logs.md
      - Importing other tools' recordings: importers.md
      - What a log holds (info): replay-info.md
      - Angle maps: angle-map.md
      - FASTRAK captures: fastrak-capture.md
  - Batch and clusters:
      - Batch deformation: batch.md
      - Checks before and after: batch-checks.md
      - Two hands in batch: batch-two-hands.md
      - On a cluster: cluster.md
  - The method:
      - What the core computes: method.md
      - The earlier method and deformation quality: earlier-method.md
      - "Comparison: summary": compare/summary.md
      - "Comparison: table 1": compare/table1.md
      - "Comparison: verdict": compare/verdict.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Platforms: platforms.md
  - Developing: developing.md
  - API reference:
      - api/index.md
      - handsculpt: api/handsculpt.md
      - handsculpt.logs: api/logs.md
      - handsculpt.blender: api/blender.md
      - handsculpt.batch: api/batch.md
      - The C++ core: api/cpp.md
