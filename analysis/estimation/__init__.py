"""PMUs and the tracking state estimator: frames, estimator, metrics, its C generator."""
