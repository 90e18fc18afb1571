# The docs site: pip install ".[docs]" && mkdocs build --strict (CI: .ci/run). --strict fails on any
# warning: a broken link or anchor, or a docstring naming an object that does not exist.
site_name: e2r
site_description: Diverse open-loop grasping repertoires in PyBullet or MuJoCo with E2R (Explore-Refine-Regenerate) and its baselines
docs_dir: docs
site_dir: site
# docs/results/ holds committed run data: its notes, reports and figures are pages of the site, the
# runs' repertoires and arrays are not (they are data for e2r, read from a clone)
exclude_docs: |
  results/**/runs/
  *.npz
validation:
  anchors: warn          # a link to a missing heading fails --strict too (mkdocs' default only logs it)
nav:
  - Home: index.md
  - Guides:
      - Running searches: usage.md
      - Run directories: outputs.md
      - Campaigns and metrics: campaigns.md
      - Robustness: robustness.md
      - Grasp audit: audit.md
      - Export and view: export.md
      - Robots, objects, packs: assets.md
      - The method: method.md
      - Fidelity to the paper and qd_grasp: fidelity.md
      - MuJoCo backend: mujoco.md
      - PyBullet vs MuJoCo: mujoco-parity.md
      - Throughput: throughput.md
      - Mutation variances: variance-sweep.md
      - GPU batching: gpu-batched.md
  - Results:
      - kuka_claw campaign: results/campaign-kuka_claw/README.md
      - kuka_claw campaign report: results/campaign-kuka_claw/report.md
      - baxter_2f + gelatin_box campaign (MuJoCo): results/campaign-baxter_2f-gelatin_box/README.md
      - baxter_2f + gelatin_box report: results/campaign-baxter_2f-gelatin_box/report.md
      - baxter_2f + gelatin_box replay: results/campaign-baxter_2f-gelatin_box/REPLAY.md
      - PyBullet spot-check: results/spotcheck-pybullet-baxter_2f-gelatin_box/README.md
      - PyBullet spot-check report: results/spotcheck-pybullet-baxter_2f-gelatin_box/report.md
      - Seeded robustness campaign: results/robustness-kuka_claw-seeded/README.md
      - First success, kuka_claw + pb_mug: results/first-success-kuka_claw-pb_mug.md
  - API reference:
      - e2r: api/e2r.md
      - e2r.algorithms: api/algorithms.md
      - e2r.core: api/core.md
      - e2r.assets: api/assets.md
      - e2r.physics: api/physics.md
      - e2r.runs: api/runs.md
      - e2r.metrics: api/metrics.md
      - e2r.analysis: api/analysis.md
      - e2r.export: api/export.md
  - Changelog: changelog.md
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:     # docs/changelog.md includes the repository's CHANGELOG.md
      base_path: [.]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]       # read statically from the checkout (griffe): no install, no simulator import
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            extensions:        # Sphinx roles (:func:`x`) in the docstrings -> checked cross-references
              - tools/griffe_sphinx_roles.py:SphinxRoles
