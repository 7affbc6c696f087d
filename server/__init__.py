"""polycheck HTTP service (FastAPI + uvicorn): predictions and ego plans in, per-plan verdicts out."""
