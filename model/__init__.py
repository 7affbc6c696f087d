"""polycheck predictor: a torch model that emits per-actor polynomial trajectory coefficients."""
