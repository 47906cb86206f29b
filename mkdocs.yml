# The reference documentation as a site: `mkdocs build --strict` (a dev extra) fails on a broken
# link or anchor, a page missing from the nav, or a nav entry without its page.
site_name: artuga
docs_dir: docs
# Pages link to measurement results by their repository path (../benchmarks/results/...); the
# hook adds those files to the site, so the links resolve here too and are validated like any other.
hooks:
  - scripts/mkdocs_repo_files.py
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
nav:
  - Home: index.md
  - Reference:
      - synth.md
      - ingest.md
      - calibration.md
      - extrinsics.md
      - projection.md
      - fusion.md
      - annotate.md
      - augment.md
      - model.md
      - metrics.md
      - eval.md
      - lander.md
      - view.md
      - pipeline.md
      - scale.md
      - formats.md
      - cli.md
  - Experiments:
      - experiments/index.md
      - Detector:
          - experiments/model-size.md
          - experiments/stem-widths.md
          - experiments/model-speed.md
          - experiments/fused-inference.md
          - experiments/train-recipe.md
          - experiments/lr-schedule.md
          - experiments/focal-alpha.md
          - experiments/box-losses.md
          - experiments/heavy-fog.md
      - Augmentation:
          - experiments/activation-shares.md
          - experiments/close-range-thermal.md
          - experiments/augment-speed.md
      - Geometry and labelling:
          - experiments/extrinsics-accuracy.md
          - experiments/projection-speed.md
          - experiments/fusion-speed.md
          - experiments/ingest-speed.md
          - experiments/annotate-accuracy.md
      - Lander:
          - experiments/lander-must-show.md
          - experiments/lander-stopping.md
          - experiments/lander-threads.md
          - experiments/lander-vs-sb3.md
          - experiments/lander-choices.md
          - experiments/lander-perception.md
          - experiments/closed-loop-conditions.md
