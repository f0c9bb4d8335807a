# docs/ as a static site: `make docs` (site/), and tests/test_docs.py builds it the same
# way. Strict: a warning fails the build, and every kind of broken link is a warning.
site_name: mavkin
site_description: A MAVLink ground-station service for attitude monitoring and dead reckoning
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
  highlightjs: false
markdown_extensions:
  - toc:
      permalink: true
  - tables
nav:
  - Home: index.md
  - User guide: guide.md
  - API reference: api.md
  - The estimator: estimator.md
  - Accuracy: accuracy.md
  - Speed: speed.md
  - Benchmarks: benchmarks.md
  - Reliability: reliability.md
  - Architecture: architecture.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
