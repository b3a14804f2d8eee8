# `make docs`: the user guide (docs/*.md) and the API reference (mkdocstrings, from the docstrings) as one
# site in build/docs/, built with --strict: every warning, broken link or anchor fails the build.
site_name: robosync
site_description: FMI co-simulation of master-slave robot synchronization
docs_dir: docs
site_dir: build/docs
use_directory_urls: false
strict: true
exclude_docs: |
  *.py
theme:
  name: material
  font: false            # the system fonts: the site loads nothing from outside
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
hooks:
  - docs/hooks.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Running scenarios: running.md
  - Checkpoints and resume: checkpoints.md
  - The papers' studies: papers.md
  - Your robot from a URDF: robot-from-urdf.md
  - CAN fault studies and HIL: can-and-hil.md
  - CAN networks as FMI-LS-BUS: lsbus.md
  - Our FMUs in other tools: other-tools.md
  - Scenario file reference: scenario-reference.md
  - Python API and pytest plugin: python-api.md
  - Architecture: architecture.md
  - Performance: performance.md
  - Developing and testing: development.md
  - Background:
      - The CFT surrogate robot: cft4_surrogate.md
      - CFT with elastic belts: cft4_flex.md
      - Encoder quantization: encoder_quantization.md
  - API reference:
      - orchestrator: api/orchestrator.md
      - orchestrator.testing: api/testing.md
      - orchestrator.pytest_plugin: api/pytest_plugin.md
      - orchestrator.scenario: api/scenario.md
      - orchestrator.execution: api/execution.md
      - orchestrator.resources: api/resources.md
      - orchestrator.errors: api/errors.md
      - orchestrator.can: api/can.md
