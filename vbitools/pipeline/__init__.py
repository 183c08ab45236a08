"""Scenario files and the pipelines over them: preflight checks, estimation over a simulation or a recording, comparison of estimators and the paper reproduction."""
