"""What ``sprayplan plan`` writes: plan.json, plan.geojson, report.json and plan.png."""
