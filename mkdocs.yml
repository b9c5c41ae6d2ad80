site_name: convoy-gcs
site_description: A ground station for coordinated convoy protection by teams of UAVs
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default
hooks:
  - docs/hooks/generate.py
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Operating:
      - gcs serve and the API: operating.md
      - The operator's dashboard: dashboard.md
      - Forwarding, takeover, telemetry logs: forwarding.md
      - Scenarios and gcs run: scenarios.md
      - Fixed-wing teams (ArduPlane): fixed-wing.md
      - Plane dispatch times: plane-dispatch-times.md
      - "Plane dispatch times, flown": plane-flown-times.md
      - "Plane operations: end of mission, rover speed": plane-ops.md
  - The planner: planner.md
  - Simulators:
      - The built-in simulator against ArduPilot: simulator.md
      - The built-in plane against ArduPlane: plane-sim.md
      - Backends side by side: backends.md
  - Measurements:
      - Reliability: reliability.md
      - Evaluation (exact optimum): evaluation.md
      - Load: load.md
      - Reliability (history): reliability-history.md
      - Evaluation (history): evaluation-history.md
  - Reference:
      - Command line (gcs --help): reference/cli.md
      - API schema: reference/api.md
