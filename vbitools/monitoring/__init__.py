"""Monitoring a bridge over many passes: baselines, control charts and alarms (``docs/monitoring.md``)."""
