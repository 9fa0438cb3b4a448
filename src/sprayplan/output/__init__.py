"""Files and pictures of a plan: plan.json, plan.geojson, setpoints.csv, the autopilot's
mission files, report.json and the plots; :func:`~.plan_folder.write_plan` writes them all."""
