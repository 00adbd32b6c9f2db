"""The evaluation report (`drake-push report`): `drake_push.report.markdown.write_report`
reads evaluation folders (`loading`: conditions, told apart by model where two share a name;
their campaign, sensor and model to group by) and writes report.md with an overview and the
per-cell figures (`breakdown`), the delivery table (`delivery`), the in-loop σ_l calibration
(`uncertainty`), its success tables (`tables`, also the campaign summary's; a
trial's cell from `cells`: a family object's shape class), failure reasons (`failures`),
metrics and Wilcoxon tests (`statistics`) and figures (`figures`).

This package imports nothing on its own: `drake_push.experiments.campaign` uses `tables`, and
the report's other modules read campaign folders through `drake_push.experiments`.
"""
