# The docs site: `make docs` builds it into build/site (mkdocs build --strict: every warning an error).
# Why MkDocs: the pages already exist as Markdown (docs/*.md, readable on the forge as they are), and
# mkdocstrings' Python handler reads the docstrings statically with griffe, so the API reference is built
# without importing the package: no ROS, no numba compile, no rclpy on the machine that builds the docs.
site_name: excavator_dynamics
site_description: Hydraulic excavator dynamics (Kane's equations, Šalinić et al. 2014) and its ROS 2 simulator node
docs_dir: docs
strict: true
# docs/hooks/tables.py replaces `<!-- table: NAME -->` markers with the parameter and topic tables, generated
# from the code's one source (ros/parameter_table.py, recording/topics.py); imports no ROS, compiles nothing.
hooks:
  - docs/hooks/tables.py
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Installing: install.md
  - Using it:
      - The node: node.md
      - Recording and the bag tools: recording.md
      - Sensors: sensors.md
      - Viewing it: viewing.md
      - Sweeps: sweep.md
      - Faults and bad input: faults.md
  - The model:
      - The paper's model and our choices: model.md
      - Frames: frames.md
      - Soil: soil.md
      - Hydraulics: hydraulics.md
      - The packaged machines: machines.md
  - The code:
      - Architecture: architecture.md
      - API reference: api.md
      - Testing: testing.md
      - Performance: performance.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
